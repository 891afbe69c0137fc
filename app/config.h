#pragma once
// The one configuration loader (DESIGN.md: libraries never read YAML). A config is a YAML mapping
// whose scalar leaves are named by dotted keys ("mesh.min_weight"); every key must be declared in
// the schema of the command that reads it, and `--set key=value` overrides a value. Unknown keys,
// wrong types and malformed YAML throw InputError naming the file, line and key.
// docs/configuration.md lists every key.

#include <map>
#include <string>
#include <vector>

namespace dg::cli {

enum class ConfigType { kString, kDouble, kInt, kBool };

struct ConfigKey {
  std::string name;  ///< dotted key
  ConfigType type;
  std::string default_value;  ///< as it would be written in YAML
  std::string doc;            ///< one line, with the unit
};

class Config {
 public:
  /// Defaults only.
  explicit Config(std::vector<ConfigKey> schema);

  /// Reads `path` (YAML). Throws InputError(path, line, key) for an unknown key, a value of the
  /// wrong type, a non-scalar leaf, or a YAML syntax error.
  void LoadFile(const std::string& path);
  /// Applies "key=value" (from --set). Throws InputError(key "--set ...") when malformed/unknown.
  void Set(const std::string& assignment);
  /// The prelude of every command: LoadFile(path) when path is not empty, then each --set.
  void Load(const std::string& path, const std::vector<std::string>& assignments);

  std::string GetString(const std::string& key) const;
  double GetDouble(const std::string& key) const;
  int GetInt(const std::string& key) const;
  bool GetBool(const std::string& key) const;

  /// Where each value came from ("default", "FILE:LINE", "--set"), for reports.
  std::map<std::string, std::string> Sources() const;
  /// All values as strings, for reports.
  std::map<std::string, std::string> Values() const;
  const std::vector<ConfigKey>& schema() const { return schema_; }
  /// The current values as a commented YAML document (nested by the dotted keys).
  std::string DescribeYaml() const;

 private:
  const ConfigKey& Find(const std::string& key, const std::string& file, int line) const;
  void Assign(const std::string& key, const std::string& value, const std::string& file, int line,
              const std::string& source);

  std::vector<ConfigKey> schema_;
  std::map<std::string, std::string> values_;
  std::map<std::string, std::string> sources_;
};

}  // namespace dg::cli
