#include "app/config.h"

#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <functional>

#include "core/error.h"

namespace dg::cli {

namespace {

bool ParseBool(const std::string& v, bool* out) {
  if (v == "true" || v == "on" || v == "yes") {
    *out = true;
    return true;
  }
  if (v == "false" || v == "off" || v == "no") {
    *out = false;
    return true;
  }
  return false;
}

bool ParseNumber(const std::string& v, double* out) {
  errno = 0;
  char* end = nullptr;
  *out = std::strtod(v.c_str(), &end);
  return !v.empty() && end && *end == '\0' && errno == 0 && std::isfinite(*out);
}

const char* TypeName(ConfigType t) {
  switch (t) {
    case ConfigType::kString:
      return "a string";
    case ConfigType::kDouble:
      return "a number";
    case ConfigType::kInt:
      return "an integer";
    case ConfigType::kBool:
      return "true or false";
  }
  return "?";
}

}  // namespace

Config::Config(std::vector<ConfigKey> schema) : schema_(std::move(schema)) {
  for (const ConfigKey& k : schema_) {
    values_[k.name] = k.default_value;
    sources_[k.name] = "default";
  }
}

const ConfigKey& Config::Find(const std::string& key, const std::string& file, int line) const {
  for (const ConfigKey& k : schema_) {
    if (k.name == key) return k;
  }
  std::string known;
  for (const ConfigKey& k : schema_) known += (known.empty() ? "" : ", ") + k.name;
  throw InputError(ErrorContext{file, line, key}, "unknown key (known keys: " + known + ")");
}

void Config::Assign(const std::string& key, const std::string& value, const std::string& file,
                    int line, const std::string& source) {
  const ConfigKey& k = Find(key, file, line);
  double number = 0.0;
  bool flag = false;
  bool ok = true;
  switch (k.type) {
    case ConfigType::kString:
      break;
    case ConfigType::kDouble:
      ok = ParseNumber(value, &number);
      break;
    case ConfigType::kInt:
      ok = ParseNumber(value, &number) && number == std::floor(number);
      break;
    case ConfigType::kBool:
      ok = ParseBool(value, &flag);
      break;
  }
  if (!ok) {
    throw InputError(ErrorContext{file, line, key},
                     std::string("expected ") + TypeName(k.type) + ", got '" + value + "'");
  }
  values_[key] = value;
  sources_[key] = source;
}

void Config::LoadFile(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw InputError(path, "cannot open config file");
  } catch (const YAML::Exception& e) {
    throw InputError(path, e.mark.line + 1, "YAML syntax error: " + e.msg);
  }
  if (root.IsNull()) return;  // an empty file is a valid config with defaults
  if (!root.IsMap()) throw InputError(path, 1, "a config must be a YAML mapping of keys");
  std::function<void(const YAML::Node&, const std::string&)> walk = [&](const YAML::Node& node,
                                                                        const std::string& prefix) {
    for (const auto& kv : node) {
      const int line = kv.first.Mark().line + 1;
      // A complex key ("? {a: 1}: ...") or an alias to one is valid YAML but never a config key.
      if (!kv.first.IsScalar()) {
        throw InputError(ErrorContext{path, line, prefix + "?"},
                         "a key must be a plain name, not a mapping or a list");
      }
      const std::string key = prefix + kv.first.Scalar();
      if (kv.second.IsMap()) {
        walk(kv.second, key + ".");
      } else if (kv.second.IsScalar()) {
        Assign(key, kv.second.Scalar(), path, line, path + ":" + std::to_string(line));
      } else {
        Find(key, path, line);  // unknown keys first, then the shape
        throw InputError(ErrorContext{path, line, key}, "expected a single value");
      }
    }
  };
  try {
    walk(root, "");
  } catch (const YAML::Exception& e) {  // anything yaml-cpp rejects while walking is bad input
    throw InputError(path, e.mark.line + 1, "YAML error: " + e.msg);
  }
}

void Config::Set(const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw InputError(ErrorContext{"--set " + assignment, 0, ""}, "expected key=value");
  }
  Assign(assignment.substr(0, eq), assignment.substr(eq + 1), "--set", 0, "--set");
}

void Config::Load(const std::string& path, const std::vector<std::string>& assignments) {
  if (!path.empty()) LoadFile(path);
  for (const std::string& a : assignments) Set(a);
}

std::string Config::GetString(const std::string& key) const { return values_.at(key); }

double Config::GetDouble(const std::string& key) const {
  return std::strtod(values_.at(key).c_str(), nullptr);
}

int Config::GetInt(const std::string& key) const { return static_cast<int>(GetDouble(key)); }

bool Config::GetBool(const std::string& key) const {
  bool b = false;
  ParseBool(values_.at(key), &b);
  return b;
}

std::string Config::DescribeYaml() const {
  std::string out;
  std::string section;
  for (const ConfigKey& k : schema_) {
    const auto dot = k.name.rfind('.');
    const std::string prefix = dot == std::string::npos ? "" : k.name.substr(0, dot);
    const std::string leaf = dot == std::string::npos ? k.name : k.name.substr(dot + 1);
    if (prefix != section) {
      if (!prefix.empty()) out += prefix + ":\n";
      section = prefix;
    }
    out += (prefix.empty() ? "" : "  ") + leaf + ": " + values_.at(k.name) + "  # " + k.doc + "\n";
  }
  return out;
}

std::map<std::string, std::string> Config::Sources() const { return sources_; }
std::map<std::string, std::string> Config::Values() const { return values_; }

}  // namespace dg::cli
