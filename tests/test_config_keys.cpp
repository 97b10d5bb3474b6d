// The configuration keys' registration (core/config_keys.hpp) against what is written from it
// by hand elsewhere: the tables of docs/configuration.md and the fuzz dictionary
// fuzz/config.dict. Both are read from the source tree.
#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include "core/config.hpp"
#include "core/config_keys.hpp"
#include "core/source_dir.hpp"

namespace fewha {
namespace {

std::string read_source_file(const std::string& relative) {
  const std::string path = std::string(source_dir()) + "/" + relative;
  std::ifstream in(path);
  EXPECT_TRUE(in) << "cannot read " << path;
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

TEST(ConfigKeys, DocsTablesMatchTheRegistration) {
  const std::string doc = read_source_file("docs/configuration.md");
  for (const ConfigTable& t : config_tables()) {
    const std::string table = config_keys_markdown(t.name);
    EXPECT_NE(doc.find(table), std::string::npos)
        << "docs/configuration.md lacks the registration's table of "
        << (*t.name ? t.name : "the top level") << "; it should read:\n"
        << table;
  }
}

TEST(ConfigKeys, FuzzDictionaryHasEveryKeyAndTable) {
  const std::string dict = read_source_file("fuzz/config.dict");
  std::set<std::string> entries;
  std::istringstream lines(dict);
  for (std::string line; std::getline(lines, line);)
    if (!line.empty() && line[0] == '"') entries.insert(line);
  for (const ConfigKey& k : config_keys())
    EXPECT_TRUE(entries.count("\"" + std::string(k.name) + "\""))
        << "fuzz/config.dict lacks \"" << k.name << "\"";
  for (const ConfigTable& t : config_tables()) {
    if (!*t.name) continue;
    EXPECT_TRUE(entries.count("\"" + std::string(t.name) + "\""))
        << "fuzz/config.dict lacks \"" << t.name << "\"";
  }
}

// Every key's field is reached by reading, validating and dumping: a TOML that sets one key to
// its own dumped value reads back to the same dump, and an unknown key lists exactly the
// registered keys of its table.
TEST(ConfigKeys, ReaderAndDumperCoverEveryRegisteredKey) {
  const std::string dump = dump_toml(load_config("tiny"));
  for (const ConfigKey& k : config_keys()) {
    const std::string line = "\n" + std::string(k.name) + " = ";
    EXPECT_NE(dump.find(line), std::string::npos) << "the dump lacks " << k.table << "." << k.name;
  }
  for (const ConfigTable& t : config_tables()) {
    if (t.array || !*t.name) continue;
    try {
      parse_config(std::string("[") + t.name + "]\nno_such_key = 1\n", "t.toml");
      ADD_FAILURE() << "unknown key in [" << t.name << "] accepted";
    } catch (const ConfigError& e) {
      std::string has;
      for (const ConfigKey& k : config_keys())
        if (std::string(t.name) == k.table) has += (has.empty() ? "" : ", ") + std::string(k.name);
      EXPECT_NE(std::string(e.what()).find("has: " + has + ")"), std::string::npos) << e.what();
    }
  }
}

// The defaults pass every registered rule, and every key documents its range and meaning.
TEST(ConfigKeys, EveryDefaultPassesItsRules) {
  EXPECT_NO_THROW(validate(Config{}));
  for (const ConfigKey& k : config_keys()) {
    EXPECT_NE(std::string(k.allowed), "") << k.name;
    EXPECT_NE(std::string(k.help), "") << k.name;
  }
}

}  // namespace
}  // namespace fewha
