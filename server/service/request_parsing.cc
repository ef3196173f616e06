#include "server/service/request_parsing.h"

#include <algorithm>
#include <cstdint>
#include <map>

#include "common/utf8.h"

namespace seam {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::FileDescriptor;

constexpr int kMaxDepth = 100;  // protobuf's default recursion limit

enum WireType : uint32_t {
  kVarint = 0,
  kFixed64 = 1,
  kLengthDelimited = 2,
  kStartGroup = 3,
  kEndGroup = 4,
  kFixed32 = 5,
};

// The wire type a field's values are written with, unpacked.
uint32_t ExpectedWireType(const FieldDescriptor& field) {
  switch (field.type()) {
    case FieldDescriptor::TYPE_STRING:
    case FieldDescriptor::TYPE_BYTES:
    case FieldDescriptor::TYPE_MESSAGE: return kLengthDelimited;
    case FieldDescriptor::TYPE_GROUP: return kStartGroup;
    case FieldDescriptor::TYPE_FIXED64:
    case FieldDescriptor::TYPE_SFIXED64:
    case FieldDescriptor::TYPE_DOUBLE: return kFixed64;
    case FieldDescriptor::TYPE_FIXED32:
    case FieldDescriptor::TYPE_SFIXED32:
    case FieldDescriptor::TYPE_FLOAT: return kFixed32;
    default: return kVarint;
  }
}

// The size of a packed element: 8 or 4 for fixed-width types, 0 for varints.
size_t FixedWidth(const FieldDescriptor& field) {
  switch (ExpectedWireType(field)) {
    case kFixed64: return 8;
    case kFixed32: return 4;
    default: return 0;
  }
}

// The byte at `at` as "0xff".
std::string HexByte(const char* at) {
  static constexpr char kDigits[] = "0123456789abcdef";
  const auto b = static_cast<uint8_t>(*at);
  return std::string("0x") + kDigits[b >> 4] + kDigits[b & 0xf];
}

// Walks the wire format as protobuf's parser does, stopping at the first thing it refuses.
class WireWalker {
 public:
  explicit WireWalker(std::string_view bytes) : begin_(bytes.data()), end_(bytes.data() + bytes.size()) {}

  std::optional<std::string> Walk(const Descriptor& type) {
    const char* p = begin_;
    return Fields(p, end_, &type, "", 0, 0, nullptr);
  }

 private:
  std::string At(const char* p) const { return "byte " + std::to_string(p - begin_); }

  // A varint of at most 10 bytes; false when it runs to `end` first or is longer.
  static bool ReadVarint(const char*& p, const char* end, uint64_t& value) {
    value = 0;
    for (int shift = 0; shift < 70; shift += 7) {
      if (p >= end) return false;
      const uint8_t b = static_cast<uint8_t>(*p++);
      if (shift < 64) value |= static_cast<uint64_t>(b & 0x7f) << shift;
      if ((b & 0x80) == 0) return true;
    }
    return false;
  }

  // A length: at most 5 bytes and below 2^31 - 16, as protobuf's ReadSize reads it.
  static bool ReadLength(const char*& p, const char* end, uint64_t& length) {
    length = 0;
    for (int shift = 0; shift < 35; shift += 7) {
      if (p >= end) return false;
      const uint8_t b = static_cast<uint8_t>(*p++);
      length |= static_cast<uint64_t>(b & 0x7f) << shift;
      if ((b & 0x80) == 0) return length <= uint64_t{0x7fffffff} - 16;
    }
    return false;
  }

  // A tag: at most 5 bytes, kept to 32 bits as protobuf's ReadTag keeps it.
  static bool ReadTag(const char*& p, const char* end, uint32_t& tag) {
    uint64_t value = 0;
    for (int shift = 0; shift < 35; shift += 7) {
      if (p >= end) return false;
      const uint8_t b = static_cast<uint8_t>(*p++);
      value |= static_cast<uint64_t>(b & 0x7f) << shift;
      if ((b & 0x80) == 0) {
        tag = static_cast<uint32_t>(value);
        return true;
      }
    }
    return false;
  }

  // " (in observation.images[0])", or "" at the top level.
  static std::string Within(const std::string& path) { return path.empty() ? "" : " (in " + path + ")"; }

  // How a field is named in problems: its path, or "field N" when `type` does not know it.
  static std::string Name(const FieldDescriptor* field, uint32_t number, const std::string& path, int index) {
    if (field == nullptr) return "field " + std::to_string(number) + (path.empty() ? "" : " of " + path);
    std::string name = path.empty() ? field->name() : path + "." + field->name();
    if (index >= 0) name += "[" + std::to_string(index) + "]";
    return name;
  }

  // The fields in [p, end) as `type` (null inside an unknown group: every field unknown).
  // `end_group`: the field number of the group being read, 0 for a message; `closed` is
  // set when its end tag was found. On success p is at `end`, or just past that end tag.
  std::optional<std::string> Fields(const char*& p, const char* end, const Descriptor* type, const std::string& path,
                                    int depth, uint32_t end_group, bool* closed) {
    std::map<int, int> occurrences;  // per repeated message field, to name its elements
    while (p < end) {
      const char* tag_at = p;
      uint32_t tag = 0;
      if (!ReadTag(p, end, tag)) {
        return p >= end ? "the request ends inside a field tag at " + At(tag_at) + Within(path)
                        : "malformed field tag at " + At(tag_at) + " (a varint of more than 5 bytes)" + Within(path);
      }
      const uint32_t number = tag >> 3;
      const uint32_t wire = tag & 7;
      if (wire == kEndGroup) {
        if (end_group != 0 && number == end_group) {
          *closed = true;
          return std::nullopt;
        }
        return "unexpected end-group tag for field " + std::to_string(number) + " at " + At(tag_at) + Within(path);
      }
      if (number == 0) {
        return "invalid field number 0 at " + At(tag_at) + " (tag byte " + HexByte(tag_at) + ")" + Within(path);
      }
      const FieldDescriptor* field = type != nullptr ? type->FindFieldByNumber(static_cast<int>(number)) : nullptr;
      // A known field sent with another wire type is an unknown field to protobuf too.
      const bool packed = field != nullptr && field->is_packable() && wire == kLengthDelimited;
      if (field != nullptr && wire != ExpectedWireType(*field) && !packed) field = nullptr;
      int index = -1;
      if (field != nullptr && field->is_repeated() && field->type() == FieldDescriptor::TYPE_MESSAGE) {
        index = occurrences[field->number()]++;
      }
      const std::string name = Name(field, number, path, index);
      switch (wire) {
        case kVarint: {
          uint64_t ignored = 0;
          if (!ReadVarint(p, end, ignored)) {
            return p >= end ? "the request ends inside " + name + " (a varint at " + At(tag_at) + ")"
                            : "malformed varint in " + name + " at " + At(tag_at) + " (more than 10 bytes)";
          }
          break;
        }
        case kFixed64:
        case kFixed32: {
          const size_t width = wire == kFixed64 ? 8 : 4;
          if (static_cast<size_t>(end - p) < width) {
            return "the request ends inside " + name + " (" + std::to_string(width) + " bytes at " + At(p) + ", " +
                   std::to_string(end - p) + " remain)";
          }
          p += width;
          break;
        }
        case kLengthDelimited: {
          const char* length_at = p;
          uint64_t length = 0;
          if (!ReadLength(p, end, length)) {
            return p >= end ? "the request ends inside the length of " + name + " at " + At(length_at)
                            : "malformed length of " + name + " at " + At(length_at) + " (not a size below 2 GiB)";
          }
          const auto remain = static_cast<uint64_t>(end - p);
          const bool truncated = length > remain;
          const char* value_end = p + std::min(length, remain);
          // A truncated message is walked as far as its bytes go, to name the innermost
          // field that is cut off; a truncated string or packed field is just truncated.
          if (field != nullptr && (!truncated || (field->type() == FieldDescriptor::TYPE_MESSAGE && !packed))) {
            if (auto problem = Value(*field, packed, p, value_end, name, depth)) return problem;
          }
          if (truncated) {
            return "the request ends inside " + name + ": it declares " + std::to_string(length) + " bytes at " +
                   At(p) + " but " + std::to_string(remain) + " remain (truncated?)";
          }
          p = value_end;
          break;
        }
        case kStartGroup: {
          if (depth + 1 > kMaxDepth) return name + " at " + At(tag_at) + " nests deeper than 100 levels";
          bool group_closed = false;
          if (auto problem = Fields(p, end, nullptr, name, depth + 1, number, &group_closed)) return problem;
          if (!group_closed) {
            return "the request ends inside " + name + ", a group opened at " + At(tag_at) + " and never closed";
          }
          break;
        }
        default:
          return "invalid wire type " + std::to_string(wire) + " for " + name + " at " + At(tag_at) + " (tag byte " +
                 HexByte(tag_at) + "): not a protobuf encoding";
      }
    }
    return std::nullopt;
  }

  // A known length-delimited field's value, [p, value_end), which may stop short of the
  // declared length when the request is truncated: a nested message is walked as far as
  // its bytes go, a proto3 string checked for UTF-8, packed values checked whole.
  std::optional<std::string> Value(const FieldDescriptor& field, bool packed, const char* p, const char* value_end,
                                   const std::string& name, int depth) {
    if (packed) {
      const size_t width = FixedWidth(field);
      if (width > 0) {
        if (static_cast<size_t>(value_end - p) % width != 0) {
          return name + " at " + At(p) + ": a packed field of " + std::to_string(value_end - p) +
                 " bytes is not a whole number of " + std::to_string(width) + "-byte values";
        }
        return std::nullopt;
      }
      while (p < value_end) {
        const char* value_at = p;
        uint64_t ignored = 0;
        if (!ReadVarint(p, value_end, ignored)) return "malformed packed varint in " + name + " at " + At(value_at);
      }
      return std::nullopt;
    }
    if (field.type() == FieldDescriptor::TYPE_MESSAGE) {
      if (depth + 1 > kMaxDepth) return name + " at " + At(p) + " nests deeper than 100 levels";
      const char* q = p;
      return Fields(q, value_end, field.message_type(), name, depth + 1, 0, nullptr);
    }
    if (field.type() == FieldDescriptor::TYPE_STRING && field.file()->syntax() == FileDescriptor::SYNTAX_PROTO3) {
      if (auto bad = FirstInvalidUtf8(std::string_view(p, static_cast<size_t>(value_end - p)))) {
        return name + " is not valid UTF-8, as a proto3 string must be (byte " + HexByte(p + *bad) + " at " +
               At(p + *bad) + ")";
      }
    }
    return std::nullopt;
  }

  const char* begin_;
  const char* end_;
};

}  // namespace

std::optional<std::string> FindWireProblem(std::string_view bytes, const google::protobuf::Descriptor& type) {
  return WireWalker(bytes).Walk(type);
}

Status UnparsableRequestError(std::string_view bytes, const google::protobuf::Descriptor& type) {
  std::optional<std::string> problem = FindWireProblem(bytes, type);
  return InvalidArgumentError("request could not be parsed as " + type.full_name() + ": " +
                              problem.value_or("the bytes are not a valid protobuf encoding of it"));
}

}  // namespace seam
