#include "core/finite_options.hpp"

#include <cmath>
#include <cstdlib>

namespace fewha {

bool is_non_finite_number(const std::string& text) {
  const char* begin = text.c_str();
  char* end = nullptr;
  const double v = std::strtod(begin, &end);
  if (end == begin) return false;  // not a number: CLI11's conversion reports it
  while (*end == ' ' || *end == '\t') ++end;
  return *end == '\0' && !std::isfinite(v);
}

CLI::Validator finite_number() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        if (!is_non_finite_number(text)) return {};
        return "must be a finite number, got '" + text + "'";
      },
      "FINITE", "FINITE");
}

void refuse_non_finite_options(CLI::App& app) {
  for (CLI::Option* o : app.get_options({}))
    if (o->get_type_name().rfind("FLOAT", 0) == 0) o->check(finite_number());
  for (CLI::App* sub : app.get_subcommands({})) refuse_non_finite_options(*sub);
}

}  // namespace fewha
