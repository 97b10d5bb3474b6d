// Integer ranges on the bench_fewha command line (--threads, --iters): `A..B` (inclusive), lists
// `1,2,4,8`, single values, and lists of both (`1..4,8`). The result is sorted, without repeats.
// Header-only so that tests/test_bench_fewha.cpp checks the same code.
#pragma once

#include <algorithm>
#include <cctype>
#include <stdexcept>
#include <string>
#include <vector>

namespace fewha::bench {

struct RangeError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

namespace range_detail {

inline std::string trim(const std::string& s) {
  std::size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return s.substr(a, b - a);
}

// A whole decimal integer (optional sign), else nothing.
inline bool parse_int(const std::string& text, long long& value) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  std::size_t i = (t[0] == '-' || t[0] == '+') ? 1 : 0;
  if (i == t.size() || t.size() - i > 12) return false;  // 12 digits: no overflow below
  for (std::size_t k = i; k < t.size(); ++k)
    if (!std::isdigit(static_cast<unsigned char>(t[k]))) return false;
  value = std::stoll(t);
  return true;
}

}  // namespace range_detail

// Parses `text`, given to `option`; `what` names the values in messages ("thread counts"), and
// every value must lie in [min_value, max_value]. Throws RangeError with messages such as
// "--threads 0..4: thread counts must be >= 1" or "--iters 5..2: empty range".
inline std::vector<int> parse_int_range(const std::string& text, const std::string& option,
                                        const std::string& what, int min_value, int max_value) {
  using range_detail::parse_int;
  using range_detail::trim;
  const std::string prefix = option + " " + text + ": ";
  const std::string syntax =
      "expected A..B, a list like 1,2,4,8 or a single number";
  if (trim(text).empty()) throw RangeError(option + ": empty value (" + syntax + ")");
  std::vector<int> values;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = text.find(',', start);
    const std::string item =
        trim(text.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (item.empty()) throw RangeError(prefix + "empty list item (" + syntax + ")");
    long long lo = 0, hi = 0;
    const std::size_t dots = item.find("..");
    if (dots == std::string::npos) {
      if (!parse_int(item, lo)) throw RangeError(prefix + "'" + item + "' is not a number (" +
                                                 syntax + ")");
      hi = lo;
    } else {
      const std::string a = item.substr(0, dots), b = item.substr(dots + 2);
      if (!parse_int(a, lo) || !parse_int(b, hi))
        throw RangeError(prefix + "'" + item + "' is not a range A..B of whole numbers (" +
                         syntax + ")");
      if (hi < lo)
        throw RangeError(prefix + "empty range (" + std::to_string(lo) + " > " +
                         std::to_string(hi) + "; write " + std::to_string(hi) + ".." +
                         std::to_string(lo) + ")");
    }
    if (lo < min_value)
      throw RangeError(prefix + what + " must be >= " + std::to_string(min_value));
    if (hi > max_value)
      throw RangeError(prefix + what + " must be <= " + std::to_string(max_value));
    for (long long v = lo; v <= hi; ++v) values.push_back(static_cast<int>(v));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  std::sort(values.begin(), values.end());
  values.erase(std::unique(values.begin(), values.end()), values.end());
  return values;
}

// "1..4" for a contiguous run of 2 or more values, else "1,2,4,8".
inline std::string format_int_range(const std::vector<int>& values) {
  if (values.empty()) return "";
  bool contiguous = values.size() > 1;
  for (std::size_t i = 1; i < values.size(); ++i) contiguous &= values[i] == values[i - 1] + 1;
  if (contiguous) return std::to_string(values.front()) + ".." + std::to_string(values.back());
  std::string s;
  for (std::size_t i = 0; i < values.size(); ++i)
    s += (i ? "," : "") + std::to_string(values[i]);
  return s;
}

}  // namespace fewha::bench
