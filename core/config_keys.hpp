// The configuration keys, registered once: name, type, unit, range, help, default (the C++
// default of fewha::Config) and destination (the Config field). The TOML reader, the validator,
// the dumper (core/config.cpp), the docs tables of docs/configuration.md and the fuzz dictionary
// (fuzz/config.dict) come from or are checked against this table (tests/test_config_keys.cpp).
//
// Rules that tie several keys together (one azimuth per guide star, the spot sizes against the
// diffraction limit, the heights of layers and guide stars, ...) are not per key: validate()
// checks them after every key's own rules.
#pragma once

#include <cstddef>
#include <string>
#include <variant>
#include <vector>

#include "core/config.hpp"

namespace fewha {

// One rule of a key's range; the first that fails names the key, the value and the rule.
struct KeyRule {
  enum Kind {
    none,
    finite,             // a finite number
    positive,           // > 0
    non_negative,       // >= 0
    closed,             // in [lo, hi]
    half_open,          // in [lo, hi)
    physical,           // in [lo, hi], with the physics that bounds it (`text`)
    int_range,          // integer in [lo, hi]
    int_min,            // integer >= lo
    each_finite,        // every array entry finite
    each_non_negative,  // every array entry >= 0
    one_of,             // a string out of `text`, alternatives separated by '|'
    non_empty,          // a non-empty string
  };
  Kind kind = none;
  double lo = 0, hi = 0;
  const char* text = nullptr;
};

// Where a key's value lives: a pointer to the field of Config (entry i of an array of tables).
template <class T>
using FieldOf = T* (*)(Config&, std::size_t entry);
using KeyField = std::variant<FieldOf<double>, FieldOf<int>, FieldOf<unsigned>, FieldOf<bool>,
                              FieldOf<std::string>, FieldOf<std::vector<double>>>;

struct ConfigKey {
  const char* table;  // "" for the top level; "layers" and "dms" are arrays of tables
  const char* name;
  const char* unit;   // "-" if none
  const char* note;   // the comment `--dump` writes after the value (nullptr: none)
  const char* allowed;  // the range in words (docs), including the rules across keys
  const char* help;
  KeyField field;
  KeyRule rules[2];

  const char* type_name() const;  // "number", "integer", "boolean", "string", "array of numbers"
};

// Every key in the order of the structs of core/config.hpp (which is the order of reading, of
// the "has:" lists in unknown-key messages and of the dump).
const std::vector<ConfigKey>& config_keys();

// The tables in order ("" first); `array` for arrays of tables.
struct ConfigTable {
  const char* name;
  bool array;
};
const std::vector<ConfigTable>& config_tables();
std::size_t table_entries(const Config& cfg, const std::string& table);  // 1 unless an array
void resize_table(Config& cfg, const std::string& table, std::size_t entries);

// The docs table of one TOML table (`| key | type | unit | default | allowed | meaning |`),
// as docs/configuration.md carries it.
std::string config_keys_markdown(const std::string& table);

// Shortest %g text that reads back to exactly v (as_toml_float: integral values get ".0").
std::string format_config_double(double v, bool as_toml_float);

}  // namespace fewha
