// Every floating-point command-line option of every program refuses NaN and Inf ("nan", "NaN",
// "-nan", "inf", "1e999"): CLI11's own conversion and its Range check accept them, and a NaN
// gain or tolerance would run silently to a meaningless result.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace fewha {

// The validator: text that strtod reads as NaN or +-Inf is refused with "must be a finite
// number, got 'nan'" (CLI11 prefixes the option's name). Text that is no number at all is left
// to CLI11's conversion, which names the option too.
CLI::Validator finite_number();

// Adds finite_number() to every floating-point option of `app` and of its sub-commands (CLI11
// type FLOAT: double and float scalars and lists), so that no option can be forgotten. Call
// after the options are registered, before parsing.
void refuse_non_finite_options(CLI::App& app);

// The check on its own (also used by the fuzz target): true when `text` is a number strtod
// reads as NaN or +-Inf.
bool is_non_finite_number(const std::string& text);

}  // namespace fewha
