#include "io/ply.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <initializer_list>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "core/error.h"
#include "io/atomic_file.h"

namespace dg {

namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "io/ply.cc writes binary_little_endian by memcpy and needs a "
              "little-endian host");

// ---------------------------------------------------------------------------------------------
// Header model

enum class ScalarType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

std::size_t SizeOf(ScalarType type) {
  switch (type) {
    case ScalarType::kInt8:
    case ScalarType::kUint8:
      return 1;
    case ScalarType::kInt16:
    case ScalarType::kUint16:
      return 2;
    case ScalarType::kInt32:
    case ScalarType::kUint32:
    case ScalarType::kFloat32:
      return 4;
    case ScalarType::kFloat64:
      return 8;
  }
  return 0;
}

bool IsInteger(ScalarType type) {
  return type != ScalarType::kFloat32 && type != ScalarType::kFloat64;
}

const char* TypeName(ScalarType type) {
  switch (type) {
    case ScalarType::kInt8:
      return "char";
    case ScalarType::kUint8:
      return "uchar";
    case ScalarType::kInt16:
      return "short";
    case ScalarType::kUint16:
      return "ushort";
    case ScalarType::kInt32:
      return "int";
    case ScalarType::kUint32:
      return "uint";
    case ScalarType::kFloat32:
      return "float";
    case ScalarType::kFloat64:
      return "double";
  }
  return "?";
}

std::optional<ScalarType> ParseScalarType(std::string_view name) {
  if (name == "char" || name == "int8") return ScalarType::kInt8;
  if (name == "uchar" || name == "uint8") return ScalarType::kUint8;
  if (name == "short" || name == "int16") return ScalarType::kInt16;
  if (name == "ushort" || name == "uint16") return ScalarType::kUint16;
  if (name == "int" || name == "int32") return ScalarType::kInt32;
  if (name == "uint" || name == "uint32") return ScalarType::kUint32;
  if (name == "float" || name == "float32") return ScalarType::kFloat32;
  if (name == "double" || name == "float64") return ScalarType::kFloat64;
  return std::nullopt;
}

struct Property {
  std::string name;
  ScalarType type = ScalarType::kFloat32;  ///< value type; item type for lists
  bool is_list = false;
  ScalarType count_type = ScalarType::kUint8;  ///< lists only
};

struct Element {
  std::string name;
  std::int64_t count = 0;
  std::vector<Property> properties;
  int line = 0;  ///< header line of the `element` keyword
};

enum class Encoding { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct Header {
  Encoding encoding = Encoding::kAscii;
  std::vector<Element> elements;
  std::size_t body_offset = 0;  ///< first byte after the end_header line
  int body_line = 1;            ///< 1-based line number of the first body line (ASCII)
};

// ---------------------------------------------------------------------------------------------
// Small text helpers

bool IsBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

void Tokenize(std::string_view line, std::vector<std::string_view>* tokens) {
  tokens->clear();
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && IsBlank(line[i])) ++i;
    const std::size_t start = i;
    while (i < line.size() && !IsBlank(line[i])) ++i;
    if (i > start) tokens->push_back(line.substr(start, i - start));
  }
}

std::optional<std::int64_t> ParseInt64(std::string_view token) {
  std::int64_t value = 0;
  const auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
  if (ec != std::errc() || ptr != token.data() + token.size()) return std::nullopt;
  return value;
}

std::string Quote(std::string_view s) { return "'" + std::string(s) + "'"; }

// ---------------------------------------------------------------------------------------------
// Header parsing

Header ParseHeader(const std::string& path, std::string_view data) {
  Header header;
  bool have_format = false;
  std::size_t pos = 0;
  int line_number = 0;
  std::vector<std::string_view> tokens;
  while (true) {
    if (pos >= data.size()) {
      if (line_number == 0) throw InputError(path, "not a PLY file (empty file)");
      throw InputError(path, line_number, "PLY header has no 'end_header' line");
    }
    const std::size_t eol = data.find('\n', pos);
    const std::size_t line_end = eol == std::string_view::npos ? data.size() : eol;
    std::string_view line = data.substr(pos, line_end - pos);
    pos = eol == std::string_view::npos ? data.size() : eol + 1;
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);

    if (line_number == 1) {
      if (line != "ply") {
        throw InputError(path, 1, "not a PLY file (the first line must be 'ply')");
      }
      continue;
    }
    Tokenize(line, &tokens);
    if (tokens.empty()) continue;
    const std::string_view keyword = tokens[0];
    if (keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "format") {
      if (tokens.size() != 3) {
        throw InputError(path, line_number, "expected 'format <encoding> 1.0'");
      }
      if (tokens[1] == "ascii") {
        header.encoding = Encoding::kAscii;
      } else if (tokens[1] == "binary_little_endian") {
        header.encoding = Encoding::kBinaryLittleEndian;
      } else if (tokens[1] == "binary_big_endian") {
        header.encoding = Encoding::kBinaryBigEndian;
      } else {
        throw InputError(path, line_number,
                         "unsupported PLY format " + Quote(tokens[1]) +
                             " (expected ascii, binary_little_endian or binary_big_endian)");
      }
      if (tokens[2] != "1.0" && tokens[2] != "1") {
        throw InputError(path, line_number,
                         "unsupported PLY version " + Quote(tokens[2]) + " (expected 1.0)");
      }
      have_format = true;
    } else if (keyword == "element") {
      if (!have_format) throw InputError(path, line_number, "'element' before the 'format' line");
      if (tokens.size() != 3)
        throw InputError(path, line_number, "expected 'element <name> <count>'");
      const std::optional<std::int64_t> count = ParseInt64(tokens[2]);
      if (!count || *count < 0) {
        throw InputError(path, line_number,
                         "element count " + Quote(tokens[2]) + " is not a non-negative integer");
      }
      header.elements.push_back(Element{std::string(tokens[1]), *count, {}, line_number});
    } else if (keyword == "property") {
      if (header.elements.empty()) {
        throw InputError(path, line_number, "'property' before any 'element'");
      }
      Property property;
      if (tokens.size() >= 2 && tokens[1] == "list") {
        if (tokens.size() != 5) {
          throw InputError(path, line_number,
                           "expected 'property list <count type> <index type> <name>'");
        }
        const std::optional<ScalarType> count_type = ParseScalarType(tokens[2]);
        const std::optional<ScalarType> item_type = ParseScalarType(tokens[3]);
        if (!count_type) {
          throw InputError(path, line_number, "unknown property type " + Quote(tokens[2]));
        }
        if (!item_type) {
          throw InputError(path, line_number, "unknown property type " + Quote(tokens[3]));
        }
        if (!IsInteger(*count_type)) {
          throw InputError(path, line_number,
                           "list count type " + Quote(tokens[2]) + " must be an integer type");
        }
        property = Property{std::string(tokens[4]), *item_type, true, *count_type};
      } else {
        if (tokens.size() != 3)
          throw InputError(path, line_number, "expected 'property <type> <name>'");
        const std::optional<ScalarType> type = ParseScalarType(tokens[1]);
        if (!type) throw InputError(path, line_number, "unknown property type " + Quote(tokens[1]));
        property = Property{std::string(tokens[2]), *type, false, ScalarType::kUint8};
      }
      header.elements.back().properties.push_back(std::move(property));
    } else if (keyword == "end_header") {
      if (!have_format) throw InputError(path, line_number, "PLY header has no 'format' line");
      header.body_offset = pos;
      header.body_line = line_number + 1;
      return header;
    } else {
      throw InputError(path, line_number, "unknown PLY header keyword " + Quote(keyword));
    }
  }
}

// ---------------------------------------------------------------------------------------------
// What the reader does with each property of the vertex and face elements

// Slots of the vertex values array.
enum VertexSlot { kX, kY, kZ, kRed, kGreen, kBlue, kNx, kNy, kNz, kNumVertexSlots };

constexpr int kSkip = -1;       // property not used
constexpr int kListSlot = 100;  // the face's vertex index list

struct ElementPlan {
  const Element* element = nullptr;
  std::vector<int> slot;  ///< per property: a VertexSlot, kListSlot, or kSkip
};

int FindProperty(const Element& element, std::initializer_list<const char*> names) {
  for (const char* name : names) {
    for (std::size_t i = 0; i < element.properties.size(); ++i) {
      if (element.properties[i].name == name) return static_cast<int>(i);
    }
  }
  return -1;
}

struct VertexLayout {
  ElementPlan plan;
  bool has_colors = false;
  bool colors_are_float = false;
  bool has_normals = false;
};

VertexLayout PlanVertex(const std::string& path, const Element& vertex) {
  VertexLayout layout;
  layout.plan.element = &vertex;
  layout.plan.slot.assign(vertex.properties.size(), kSkip);
  auto require_scalar = [&](int index) {
    const Property& p = vertex.properties[static_cast<std::size_t>(index)];
    if (p.is_list) {
      throw InputError(path, vertex.line,
                       "vertex property " + Quote(p.name) + " must not be a list");
    }
  };
  const char* const xyz[] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    const int index = FindProperty(vertex, {xyz[k]});
    if (index < 0) {
      throw InputError(path, vertex.line,
                       std::string("vertex element has no property '") + xyz[k] + "'");
    }
    require_scalar(index);
    layout.plan.slot[static_cast<std::size_t>(index)] = kX + k;
  }

  const int red = FindProperty(vertex, {"red", "diffuse_red"});
  const int green = FindProperty(vertex, {"green", "diffuse_green"});
  const int blue = FindProperty(vertex, {"blue", "diffuse_blue"});
  if (red >= 0 || green >= 0 || blue >= 0) {
    if (red < 0 || green < 0 || blue < 0) {
      throw InputError(path, vertex.line,
                       "vertex colour needs all of red, green and blue, found only some");
    }
    const int channels[] = {red, green, blue};
    for (int k = 0; k < 3; ++k) {
      require_scalar(channels[k]);
      const Property& p = vertex.properties[static_cast<std::size_t>(channels[k])];
      const bool is_float = p.type == ScalarType::kFloat32 || p.type == ScalarType::kFloat64;
      if (p.type != ScalarType::kUint8 && !is_float) {
        throw InputError(path, vertex.line,
                         std::string("unsupported type '") + TypeName(p.type) +
                             "' for colour property " + Quote(p.name) +
                             " (expected uchar, or float in [0, 1])");
      }
      if (k > 0 && is_float != layout.colors_are_float) {
        throw InputError(path, vertex.line, "colour properties mix uchar and float types");
      }
      layout.colors_are_float = is_float;
      layout.plan.slot[static_cast<std::size_t>(channels[k])] = kRed + k;
    }
    layout.has_colors = true;
  }

  const int nx = FindProperty(vertex, {"nx"});
  const int ny = FindProperty(vertex, {"ny"});
  const int nz = FindProperty(vertex, {"nz"});
  if (nx >= 0 || ny >= 0 || nz >= 0) {
    if (nx < 0 || ny < 0 || nz < 0) {
      throw InputError(path, vertex.line,
                       "vertex normal needs all of nx, ny and nz, found only some");
    }
    const int channels[] = {nx, ny, nz};
    for (int k = 0; k < 3; ++k) {
      require_scalar(channels[k]);
      layout.plan.slot[static_cast<std::size_t>(channels[k])] = kNx + k;
    }
    layout.has_normals = true;
  }
  return layout;
}

ElementPlan PlanFace(const std::string& path, const Element& face) {
  ElementPlan plan;
  plan.element = &face;
  plan.slot.assign(face.properties.size(), kSkip);
  const int index = FindProperty(face, {"vertex_indices", "vertex_index"});
  if (index < 0) {
    if (face.count == 0) return plan;
    throw InputError(path, face.line,
                     "face element has no list property 'vertex_indices' (or "
                     "'vertex_index')");
  }
  const Property& p = face.properties[static_cast<std::size_t>(index)];
  if (!p.is_list) {
    throw InputError(path, face.line, "face property " + Quote(p.name) + " must be a list");
  }
  if (!IsInteger(p.type)) {
    throw InputError(
        path, face.line,
        std::string("face vertex index type '") + TypeName(p.type) + "' is not an integer type");
  }
  plan.slot[static_cast<std::size_t>(index)] = kListSlot;
  return plan;
}

ElementPlan PlanSkip(const Element& element) {
  return ElementPlan{&element, std::vector<int>(element.properties.size(), kSkip)};
}

// ---------------------------------------------------------------------------------------------
// Turning one record's values into mesh data (shared by the binary and ASCII paths)

class MeshBuilder {
 public:
  MeshBuilder(const std::string& path, const VertexLayout& layout, std::int64_t num_vertices)
      : path_(path), layout_(layout), num_vertices_(num_vertices) {}

  /// `line` is the file line (ASCII) or 0 (binary), for error messages.
  void AddVertex(const double* v, std::int64_t index, int line, Mesh* mesh) const {
    if (!std::isfinite(v[kX]) || !std::isfinite(v[kY]) || !std::isfinite(v[kZ])) {
      throw InputError(path_, line,
                       "vertex " + std::to_string(index) + " has a NaN or infinite coordinate");
    }
    mesh->vertices.emplace_back(static_cast<float>(v[kX]), static_cast<float>(v[kY]),
                                static_cast<float>(v[kZ]));
    if (layout_.has_colors) {
      Color8 c;
      for (int k = 0; k < 3; ++k) {
        double value = v[kRed + k];
        if (layout_.colors_are_float) {
          if (!std::isfinite(value)) {
            throw InputError(path_, line,
                             "vertex " + std::to_string(index) + " has a NaN or infinite colour");
          }
          value = std::clamp(std::round(value * 255.0), 0.0, 255.0);
        }
        c[k] = static_cast<std::uint8_t>(value);
      }
      mesh->colors.push_back(c);
    }
    if (layout_.has_normals) {
      mesh->normals.emplace_back(static_cast<float>(v[kNx]), static_cast<float>(v[kNy]),
                                 static_cast<float>(v[kNz]));
    }
  }

  /// Fan-triangulates the polygon `indices` (v0, vi, vi+1).
  void AddFace(const std::vector<double>& indices, std::int64_t index, int line, Mesh* mesh) const {
    if (indices.size() < 3) {
      throw InputError(path_, line,
                       "face " + std::to_string(index) + " has " + std::to_string(indices.size()) +
                           " vertices (a face needs at least 3)");
    }
    for (double i : indices) {
      if (i < 0 || i >= static_cast<double>(num_vertices_)) {
        throw InputError(path_, line,
                         "face " + std::to_string(index) + ": vertex index " +
                             std::to_string(static_cast<std::int64_t>(i)) +
                             " is out of range [0, " + std::to_string(num_vertices_) + ")");
      }
    }
    const int v0 = static_cast<int>(indices[0]);
    for (std::size_t k = 1; k + 1 < indices.size(); ++k) {
      mesh->faces.emplace_back(v0, static_cast<int>(indices[k]), static_cast<int>(indices[k + 1]));
    }
  }

 private:
  const std::string& path_;
  const VertexLayout& layout_;
  std::int64_t num_vertices_;
};

// ---------------------------------------------------------------------------------------------
// Binary body

/// Smallest number of body bytes one record of `element` can take (binary).
std::size_t MinRecordBytes(const Element& element) {
  std::size_t bytes = 0;
  for (const Property& p : element.properties) bytes += SizeOf(p.is_list ? p.count_type : p.type);
  return bytes;
}

/// True when `plan` skips every property and the element has no lists (a bulk skip).
bool IsFixedSizeSkip(const ElementPlan& plan) {
  for (std::size_t k = 0; k < plan.slot.size(); ++k) {
    if (plan.slot[k] != kSkip || plan.element->properties[k].is_list) return false;
  }
  return true;
}

template <typename T>
T LoadRaw(const char* p, bool swap) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, p, sizeof(T));
  if (swap) std::reverse(bytes, bytes + sizeof(T));
  T value;
  std::memcpy(&value, bytes, sizeof(T));
  return value;
}

double Load(const char* p, ScalarType type, bool swap) {
  switch (type) {
    case ScalarType::kInt8:
      return LoadRaw<std::int8_t>(p, false);
    case ScalarType::kUint8:
      return LoadRaw<std::uint8_t>(p, false);
    case ScalarType::kInt16:
      return LoadRaw<std::int16_t>(p, swap);
    case ScalarType::kUint16:
      return LoadRaw<std::uint16_t>(p, swap);
    case ScalarType::kInt32:
      return LoadRaw<std::int32_t>(p, swap);
    case ScalarType::kUint32:
      return LoadRaw<std::uint32_t>(p, swap);
    case ScalarType::kFloat32:
      return LoadRaw<float>(p, swap);
    case ScalarType::kFloat64:
      return LoadRaw<double>(p, swap);
  }
  return 0.0;
}

class BinaryBody {
 public:
  BinaryBody(const std::string& path, std::string_view data, std::size_t offset, bool swap)
      : path_(path),
        begin_(data.data()),
        p_(data.data() + offset),
        end_(data.data() + data.size()),
        swap_(swap) {}

  /// Reads `element.count` records; calls on_record(values, list, record index, line 0) after
  /// each one.
  template <typename OnRecord>
  void Read(const ElementPlan& plan, double* values, std::vector<double>* list,
            const OnRecord& on_record) {
    const Element& element = *plan.element;
    const std::size_t num_properties = element.properties.size();
    if (num_properties == 0) return;  // records without values take no bytes
    if (IsFixedSizeSkip(plan)) {
      const std::size_t record_bytes = MinRecordBytes(element);
      const auto count = static_cast<std::size_t>(element.count);
      const auto available = static_cast<std::size_t>(end_ - p_);
      if (count > available / record_bytes) {
        // Report the first record that does not fit.
        const auto record = static_cast<std::int64_t>(available / record_bytes);
        Truncated(element, record,
                  (p_ - begin_) +
                      static_cast<std::ptrdiff_t>((available / record_bytes + 1) * record_bytes));
      }
      p_ += count * record_bytes;
      return;
    }
    for (std::int64_t r = 0; r < element.count; ++r) {
      list->clear();
      for (std::size_t k = 0; k < num_properties; ++k) {
        const Property& property = element.properties[k];
        const int slot = plan.slot[k];
        if (!property.is_list) {
          const std::size_t size = SizeOf(property.type);
          Require(size, element, r);
          if (slot != kSkip) values[slot] = Load(p_, property.type, swap_);
          p_ += size;
          continue;
        }
        Require(SizeOf(property.count_type), element, r);
        const double count = Load(p_, property.count_type, swap_);
        p_ += SizeOf(property.count_type);
        if (count < 0) {
          throw InputError(path_, element.name + " " + std::to_string(r) +
                                      ": negative list count " +
                                      std::to_string(static_cast<std::int64_t>(count)) +
                                      " for property " + Quote(property.name));
        }
        const std::size_t item_size = SizeOf(property.type);
        const auto n = static_cast<std::size_t>(count);
        Require(n * item_size, element, r);
        if (slot == kListSlot) {
          for (std::size_t i = 0; i < n; ++i) {
            list->push_back(Load(p_ + i * item_size, property.type, swap_));
          }
        }
        p_ += n * item_size;
      }
      on_record(values, *list, r, 0);
    }
  }

 private:
  void Require(std::size_t bytes, const Element& element, std::int64_t record) const {
    if (static_cast<std::size_t>(end_ - p_) < bytes) {
      Truncated(element, record, (p_ - begin_) + static_cast<std::ptrdiff_t>(bytes));
    }
  }

  [[noreturn]] void Truncated(const Element& element, std::int64_t record,
                              std::ptrdiff_t needed_bytes) const {
    throw InputError(path_, "truncated PLY body: " + element.name + " " + std::to_string(record) +
                                " of " + std::to_string(element.count) + " needs " +
                                std::to_string(needed_bytes) + " bytes but the file has only " +
                                std::to_string(end_ - begin_));
  }

  const std::string& path_;
  const char* begin_;
  const char* p_;
  const char* end_;
  bool swap_;
};

// ---------------------------------------------------------------------------------------------
// ASCII body

class AsciiBody {
 public:
  AsciiBody(const std::string& path, std::string_view data, std::size_t offset, int first_line)
      : path_(path), data_(data), pos_(offset), line_number_(first_line - 1) {}

  template <typename OnRecord>
  void Read(const ElementPlan& plan, double* values, std::vector<double>* list,
            const OnRecord& on_record) {
    const Element& element = *plan.element;
    if (element.properties.empty()) return;  // records without values take no lines
    for (std::int64_t r = 0; r < element.count; ++r) {
      NextRecordLine(element, r);
      list->clear();
      std::size_t t = 0;
      auto next_token = [&](const Property& property) -> std::string_view {
        if (t >= tokens_.size()) {
          throw InputError(path_, line_number_,
                           element.name + " " + std::to_string(r) + ": too few values (" +
                               std::to_string(tokens_.size()) + "), property " +
                               Quote(property.name) + " is missing");
        }
        return tokens_[t++];
      };
      for (std::size_t k = 0; k < element.properties.size(); ++k) {
        const Property& property = element.properties[k];
        const int slot = plan.slot[k];
        if (!property.is_list) {
          const double value = Parse(next_token(property), property.type, element, r, property);
          if (slot != kSkip) values[slot] = value;
          continue;
        }
        const double count = Parse(next_token(property), property.count_type, element, r, property);
        if (count < 0) {
          throw InputError(path_, line_number_,
                           element.name + " " + std::to_string(r) + ": negative list count for " +
                               Quote(property.name));
        }
        for (std::int64_t i = 0; i < static_cast<std::int64_t>(count); ++i) {
          const double value = Parse(next_token(property), property.type, element, r, property);
          if (slot == kListSlot) list->push_back(value);
        }
      }
      if (t != tokens_.size()) {
        throw InputError(path_, line_number_,
                         element.name + " " + std::to_string(r) + ": " +
                             std::to_string(tokens_.size()) + " values, but the header declares " +
                             std::to_string(t));
      }
      on_record(values, *list, r, line_number_);
    }
  }

 private:
  void NextRecordLine(const Element& element, std::int64_t record) {
    while (pos_ < data_.size()) {
      const std::size_t eol = data_.find('\n', pos_);
      const std::size_t line_end = eol == std::string_view::npos ? data_.size() : eol;
      const std::string_view line = data_.substr(pos_, line_end - pos_);
      pos_ = eol == std::string_view::npos ? data_.size() : eol + 1;
      ++line_number_;
      Tokenize(line, &tokens_);
      if (!tokens_.empty()) return;
    }
    throw InputError(path_, line_number_,
                     "truncated PLY body: the file ends before " + element.name + " " +
                         std::to_string(record) + " of " + std::to_string(element.count));
  }

  double Parse(std::string_view token, ScalarType type, const Element& element, std::int64_t record,
               const Property& property) const {
    const char* first = token.data();
    const char* last = token.data() + token.size();
    if (last - first > 1 && *first == '+' && first[1] != '-') ++first;  // from_chars rejects '+'

    auto fail = [&](const std::string& what) {
      throw InputError(path_, line_number_,
                       element.name + " " + std::to_string(record) + ": property " +
                           Quote(property.name) + " value " + Quote(token) + " " + what);
    };
    if (type == ScalarType::kFloat32) {
      float value = 0.0f;
      const auto [ptr, ec] = std::from_chars(first, last, value);
      if (ec == std::errc::result_out_of_range && ptr == last) {
        // Underflow (e.g. 1e-50 written by a double-precision tool) reads as 0 or a denormal;
        // overflow is an error.
        const double wide = std::strtod(std::string(first, last).c_str(), nullptr);
        if (std::abs(wide) > std::numeric_limits<float>::max()) fail("is out of range for float");
        return static_cast<float>(wide);
      }
      if (ec != std::errc() || ptr != last) fail("is not a number");
      return value;
    }
    if (type == ScalarType::kFloat64) {
      double value = 0.0;
      const auto [ptr, ec] = std::from_chars(first, last, value);
      if (ec == std::errc::result_out_of_range && ptr == last) {
        const double wide = std::strtod(std::string(first, last).c_str(), nullptr);
        if (std::isinf(wide)) fail("is out of range for double");
        return wide;  // underflow: 0 or a denormal
      }
      if (ec != std::errc() || ptr != last) fail("is not a number");
      return value;
    }
    std::int64_t value = 0;
    const auto [ptr, ec] = std::from_chars(first, last, value);
    if (ec != std::errc() || ptr != last) {
      // Some writers print integers as "255.000000"; accept integral values.
      double as_double = 0.0;
      const auto [dptr, dec] = std::from_chars(first, last, as_double);
      if (dec != std::errc() || dptr != last || !std::isfinite(as_double) ||
          as_double != std::floor(as_double) || std::abs(as_double) > 1e12) {
        fail(std::string("is not an integer (") + TypeName(type) + ")");
      }
      value = static_cast<std::int64_t>(as_double);
    }
    std::int64_t lo = 0;
    std::int64_t hi = 0;
    switch (type) {
      case ScalarType::kInt8:
        lo = INT8_MIN;
        hi = INT8_MAX;
        break;
      case ScalarType::kUint8:
        hi = UINT8_MAX;
        break;
      case ScalarType::kInt16:
        lo = INT16_MIN;
        hi = INT16_MAX;
        break;
      case ScalarType::kUint16:
        hi = UINT16_MAX;
        break;
      case ScalarType::kInt32:
        lo = INT32_MIN;
        hi = INT32_MAX;
        break;
      default:
        hi = UINT32_MAX;
        break;
    }
    if (value < lo || value > hi) fail(std::string("is out of range for ") + TypeName(type));
    return static_cast<double>(value);
  }

  const std::string& path_;
  std::string_view data_;
  std::size_t pos_;
  int line_number_;
  std::vector<std::string_view> tokens_;
};

// ---------------------------------------------------------------------------------------------

/// The bytes of a whole file, memory-mapped when possible (no copy, no zero-filled buffer: on
/// virtual machines touching fresh memory costs more than parsing), else read into a string.
class FileBytes {
 public:
  explicit FileBytes(const std::string& path) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) throw InputError(path, "file not found");
    if (std::filesystem::is_directory(path, ec)) {
      throw InputError(path, "is a folder, not a PLY file");
    }
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) {
      throw InputError(path, std::string("cannot open file: ") + std::strerror(errno));
    }
    struct stat st {};
    if (::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && st.st_size > 0) {
      void* map = ::mmap(nullptr, static_cast<std::size_t>(st.st_size), PROT_READ,
                         MAP_PRIVATE | MAP_POPULATE, fd, 0);
      if (map != MAP_FAILED) {
        map_ = map;
        size_ = static_cast<std::size_t>(st.st_size);
        ::close(fd);
        return;
      }
    }
    // Fallback (empty or special files, mmap refused): plain reads.
    char chunk[1 << 16];
    while (true) {
      const ::ssize_t n = ::read(fd, chunk, sizeof(chunk));
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) {
        const std::string reason = std::strerror(errno);
        ::close(fd);
        throw InputError(path, "read error: " + reason);
      }
      if (n == 0) break;
      copy_.append(chunk, static_cast<std::size_t>(n));
    }
    ::close(fd);
  }
  ~FileBytes() {
    if (map_) ::munmap(map_, size_);
  }
  FileBytes(const FileBytes&) = delete;
  FileBytes& operator=(const FileBytes&) = delete;

  std::string_view view() const {
    return map_ ? std::string_view(static_cast<const char*>(map_), size_) : std::string_view(copy_);
  }

 private:
  void* map_ = nullptr;
  std::size_t size_ = 0;
  std::string copy_;
};

template <typename Body>
void ReadBody(const std::string& path, const Header& header, Body* body, std::size_t body_bytes,
              bool ascii, Mesh* mesh) {
  const Element* vertex = nullptr;
  const Element* face = nullptr;
  for (const Element& e : header.elements) {
    if (e.name == "vertex" && !vertex) vertex = &e;
    if (e.name == "face" && !face) face = &e;
  }
  if (!vertex) throw InputError(path, "PLY file has no 'vertex' element");
  if (vertex->count > std::numeric_limits<int>::max()) {
    throw InputError(path, vertex->line,
                     "too many vertices (" + std::to_string(vertex->count) + ") for int indices");
  }
  const VertexLayout layout = PlanVertex(path, *vertex);
  const ElementPlan face_plan = face ? PlanFace(path, *face) : ElementPlan{};
  const MeshBuilder builder(path, layout, vertex->count);

  // Reserve no more than the body can hold, so that a lying header cannot exhaust memory. An
  // ASCII value takes at least two bytes (a digit and a separator).
  auto capacity = [&](const Element& e) {
    const std::size_t record_bytes = ascii ? 2 * e.properties.size() : MinRecordBytes(e);
    const std::size_t most = body_bytes / std::max<std::size_t>(record_bytes, 1) + 1;
    return std::min(static_cast<std::size_t>(e.count), most);
  };
  const std::size_t num_vertices = capacity(*vertex);
  mesh->vertices.reserve(num_vertices);
  if (layout.has_colors) mesh->colors.reserve(num_vertices);
  if (layout.has_normals) mesh->normals.reserve(num_vertices);
  if (face) mesh->faces.reserve(capacity(*face));

  double values[kNumVertexSlots] = {};
  std::vector<double> list;
  for (const Element& e : header.elements) {
    if (&e == vertex) {
      body->Read(layout.plan, values, &list,
                 [&](const double* v, const std::vector<double>&, std::int64_t r, int line) {
                   builder.AddVertex(v, r, line, mesh);
                 });
    } else if (&e == face && face_plan.element) {
      body->Read(face_plan, values, &list,
                 [&](const double*, const std::vector<double>& indices, std::int64_t r, int line) {
                   builder.AddFace(indices, r, line, mesh);
                 });
    } else {
      body->Read(PlanSkip(e), values, &list,
                 [](const double*, const std::vector<double>&, std::int64_t, int) {});
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Writing

void CheckMeshForWriting(const std::string& path, const Mesh& mesh) {
  const std::size_t n = mesh.vertices.size();
  if (n > static_cast<std::size_t>(std::numeric_limits<int>::max())) {
    throw std::invalid_argument(path + ": too many vertices for a PLY with int indices");
  }
  if (!mesh.colors.empty() && mesh.colors.size() != n) {
    throw std::invalid_argument(path + ": mesh has " + std::to_string(mesh.colors.size()) +
                                " colours for " + std::to_string(n) + " vertices");
  }
  if (!mesh.normals.empty() && mesh.normals.size() != n) {
    throw std::invalid_argument(path + ": mesh has " + std::to_string(mesh.normals.size()) +
                                " normals for " + std::to_string(n) + " vertices");
  }
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int i = mesh.faces[f][k];
      if (i < 0 || static_cast<std::size_t>(i) >= n) {
        throw std::invalid_argument(path + ": face " + std::to_string(f) + " has vertex index " +
                                    std::to_string(i) + " out of range [0, " + std::to_string(n) +
                                    ")");
      }
    }
  }
}

std::string MakeHeader(const Mesh& mesh, PlyFormat format) {
  std::string h = "ply\n";
  h += format == PlyFormat::kBinary ? "format binary_little_endian 1.0\n" : "format ascii 1.0\n";
  h += "comment written by dualgrid\n";
  h += "element vertex " + std::to_string(mesh.vertices.size()) + "\n";
  h += "property float x\nproperty float y\nproperty float z\n";
  if (mesh.HasColors()) h += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (mesh.HasNormals()) h += "property float nx\nproperty float ny\nproperty float nz\n";
  if (!mesh.faces.empty()) {
    h += "element face " + std::to_string(mesh.faces.size()) + "\n";
    h += "property list uchar int vertex_indices\n";
  }
  h += "end_header\n";
  return h;
}

constexpr std::size_t kChunkBytes = 1 << 20;

void WriteBinaryBody(std::ostream& out, const Mesh& mesh) {
  const bool colors = mesh.HasColors();
  const bool normals = mesh.HasNormals();
  const std::size_t vertex_bytes = 12 + (colors ? 3 : 0) + (normals ? 12 : 0);
  std::vector<char> buffer;
  auto write_records = [&](std::size_t count, std::size_t record_bytes, const auto& fill) {
    const std::size_t per_chunk = std::max<std::size_t>(1, kChunkBytes / record_bytes);
    buffer.resize(per_chunk * record_bytes);
    for (std::size_t first = 0; first < count; first += per_chunk) {
      const std::size_t n = std::min(per_chunk, count - first);
      char* q = buffer.data();
      for (std::size_t i = first; i < first + n; ++i) q = fill(i, q);
      out.write(buffer.data(), static_cast<std::streamsize>(n * record_bytes));
    }
  };
  write_records(mesh.vertices.size(), vertex_bytes, [&](std::size_t i, char* q) {
    std::memcpy(q, mesh.vertices[i].data(), 12);
    q += 12;
    if (colors) {
      std::memcpy(q, mesh.colors[i].data(), 3);
      q += 3;
    }
    if (normals) {
      std::memcpy(q, mesh.normals[i].data(), 12);
      q += 12;
    }
    return q;
  });
  write_records(mesh.faces.size(), 13, [&](std::size_t i, char* q) {
    *q++ = 3;
    std::memcpy(q, mesh.faces[i].data(), 12);
    return q + 12;
  });
}

void WriteAsciiBody(std::ostream& out, const Mesh& mesh) {
  std::string text;
  text.reserve(kChunkBytes + 256);
  char number[64];
  auto append = [&](auto value) {
    const auto result = std::to_chars(number, number + sizeof(number), value);
    text.append(number, result.ptr);
  };
  auto flush_if_full = [&] {
    if (text.size() >= kChunkBytes) {
      out.write(text.data(), static_cast<std::streamsize>(text.size()));
      text.clear();
    }
  };
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      if (k > 0) text += ' ';
      append(mesh.vertices[i][k]);  // shortest form that reads back to the same float
    }
    if (mesh.HasColors()) {
      for (int k = 0; k < 3; ++k) {
        text += ' ';
        append(static_cast<int>(mesh.colors[i][k]));
      }
    }
    if (mesh.HasNormals()) {
      for (int k = 0; k < 3; ++k) {
        text += ' ';
        append(mesh.normals[i][k]);
      }
    }
    text += '\n';
    flush_if_full();
  }
  for (const Eigen::Vector3i& f : mesh.faces) {
    text += '3';
    for (int k = 0; k < 3; ++k) {
      text += ' ';
      append(f[k]);
    }
    text += '\n';
    flush_if_full();
  }
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
}

}  // namespace

void WritePly(const std::string& path, const Mesh& mesh, PlyFormat format) {
  CheckMeshForWriting(path, mesh);
  const std::string header = MakeHeader(mesh, format);
  WriteFileAtomically(
      path,
      [&](std::ostream& out) {
        out.write(header.data(), static_cast<std::streamsize>(header.size()));
        if (format == PlyFormat::kBinary) {
          WriteBinaryBody(out, mesh);
        } else {
          WriteAsciiBody(out, mesh);
        }
      },
      /*binary=*/true);
}

Mesh ReadPly(const std::string& path) {
  const FileBytes file(path);
  const std::string_view data = file.view();
  const Header header = ParseHeader(path, data);
  const std::size_t body_bytes = data.size() - header.body_offset;
  Mesh mesh;
  if (header.encoding == Encoding::kAscii) {
    AsciiBody body(path, data, header.body_offset, header.body_line);
    ReadBody(path, header, &body, body_bytes, /*ascii=*/true, &mesh);
  } else {
    BinaryBody body(path, data, header.body_offset,
                    /*swap=*/header.encoding == Encoding::kBinaryBigEndian);
    ReadBody(path, header, &body, body_bytes, /*ascii=*/false, &mesh);
  }
  return mesh;
}

}  // namespace dg
