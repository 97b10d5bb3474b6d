// Units of the reconstructor's inputs and outputs (docs/library.md, "Units and signs"):
//   slopes   radians of phase difference at the reference wavelength (atmosphere.wavelength,
//            500 nm) across one subaperture of size d = telescope.diameter / telescope.n_sub,
//            x then y per WFS; an NGS slope is the mean of its fine subapertures' slopes, so it
//            has the same unit. A wavefront tilt of theta (rad) across d is 2 pi d theta / lambda.
//   commands radians of phase at the reference wavelength at each actuator; the corrected phase
//            is the incoming phase minus the DMs' (a positive command removes positive phase).
#pragma once

#include "core/config.hpp"

namespace fewha {

// Slope units per arcsec of tilt: 2 pi d kArcsec / lambda_ref (MAORY, d = 0.5 m: 30.46).
double slope_rad_per_arcsec(const Config& cfg);

// Metres of wavefront (optical path) per radian of command: lambda_ref / (2 pi).
double command_metres_per_rad(const Config& cfg);

}  // namespace fewha
