// Test helper: a strict reader of the Prometheus text exposition format 0.0.4, so tests
// can check that what the server serves (prometheus-cpp's TextSerializer output) parses
// line by line, independently of the code that renders it, and look values up by name and
// labels. prometheus-cpp has no parser of its own, so the tests keep this one.
//
// It accepts what the format allows for counters, gauges and histograms (HELP/TYPE and
// other comments, labels with \\ \" \n escapes, Go and prometheus-cpp float spellings, an
// optional timestamp) and is stricter where the server promises more: no blank lines,
// every line ends in '\n', a TYPE before its family's samples and at most once, histogram
// buckets cumulative and ending in le="+Inf" equal to _count.
// Thread-safety: plain functions on values.
#pragma once

#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace seam::metrics_test {

struct ParsedSample {
  std::string name;
  std::map<std::string, std::string> labels;  // unescaped values
  double value = 0.0;
};

struct ParsedExposition {
  std::vector<ParsedSample> samples;
  std::map<std::string, std::string> types;  // family name -> "counter", ...
  std::map<std::string, std::string> helps;  // family name -> unescaped help

  // The value of the one sample with this name and exactly these labels.
  std::optional<double> Value(const std::string& name, const std::map<std::string, std::string>& labels = {}) const {
    for (const ParsedSample& s : samples) {
      if (s.name == name && s.labels == labels) return s.value;
    }
    return std::nullopt;
  }
};

namespace exposition_internal {

inline bool IsNameStart(char c, bool allow_colon) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_' || (allow_colon && c == ':');
}
inline bool IsNameChar(char c, bool allow_colon) { return IsNameStart(c, allow_colon) || (c >= '0' && c <= '9'); }

// Reads a metric (allow_colon) or label name at `pos`.
inline bool ReadName(std::string_view line, size_t* pos, bool allow_colon, std::string* out) {
  const size_t start = *pos;
  if (*pos >= line.size() || !IsNameStart(line[*pos], allow_colon)) return false;
  while (*pos < line.size() && IsNameChar(line[*pos], allow_colon)) ++*pos;
  *out = std::string(line.substr(start, *pos - start));
  return true;
}

inline bool ParseFloat(std::string_view text, double* out) {
  if (text == "+Inf" || text == "Inf") {
    *out = std::numeric_limits<double>::infinity();
    return true;
  }
  if (text == "-Inf") {
    *out = -std::numeric_limits<double>::infinity();
    return true;
  }
  if (text == "NaN" || text == "Nan") {  // Go's client spells it NaN, prometheus-cpp Nan
    *out = std::nan("");
    return true;
  }
  if (text.empty()) return false;
  const std::string copy(text);
  char* end = nullptr;
  *out = std::strtod(copy.c_str(), &end);
  // strtod also reads "inf", "nan" and hex floats, which Prometheus' parser does not.
  for (const char c : copy) {
    if (!((c >= '0' && c <= '9') || c == '.' || c == 'e' || c == 'E' || c == '+' || c == '-')) {
      return false;
    }
  }
  return end == copy.c_str() + copy.size();
}

inline std::string FamilyOf(const std::string& sample, const std::map<std::string, std::string>& types) {
  if (types.count(sample) > 0) return sample;
  for (const char* suffix : {"_bucket", "_sum", "_count"}) {
    const std::string_view s(suffix);
    if (sample.size() > s.size() && sample.compare(sample.size() - s.size(), s.size(), s) == 0) {
      const std::string base = sample.substr(0, sample.size() - s.size());
      const auto it = types.find(base);
      if (it != types.end() && it->second == "histogram") return base;
    }
  }
  return "";
}

}  // namespace exposition_internal

// Parses `text`; on failure returns nullopt and sets `*error` to the line and the reason.
inline std::optional<ParsedExposition> ParseExposition(std::string_view text, std::string* error) {
  using namespace exposition_internal;
  ParsedExposition parsed;
  std::set<std::string> families_with_samples;
  auto fail = [error](size_t line_no, std::string_view line, const std::string& why) {
    *error = "line " + std::to_string(line_no) + " '" + std::string(line) + "': " + why;
    return std::nullopt;
  };
  if (!text.empty() && text.back() != '\n') {
    *error = "the text does not end in a newline";
    return std::nullopt;
  }
  size_t line_no = 0;
  size_t start = 0;
  while (start < text.size()) {
    const size_t end = text.find('\n', start);
    const std::string_view line = text.substr(start, end - start);
    start = end + 1;
    ++line_no;
    if (line.empty()) return fail(line_no, line, "blank line");

    if (line[0] == '#') {
      if (line.rfind("# HELP ", 0) == 0 || line.rfind("# TYPE ", 0) == 0) {
        const bool is_help = line[2] == 'H';
        size_t pos = 7;
        std::string name;
        if (!ReadName(line, &pos, true, &name)) return fail(line_no, line, "bad metric name");
        if (is_help) {
          std::string help;
          if (pos < line.size()) {
            if (line[pos] != ' ') return fail(line_no, line, "no space after the name");
            for (size_t i = pos + 1; i < line.size(); ++i) {
              if (line[i] == '\\' && i + 1 < line.size() && (line[i + 1] == '\\' || line[i + 1] == 'n')) {
                help.push_back(line[i + 1] == 'n' ? '\n' : '\\');
                ++i;
              } else {
                help.push_back(line[i]);
              }
            }
          }
          if (parsed.helps.count(name) > 0) return fail(line_no, line, "second HELP");
          parsed.helps[name] = help;
        } else {
          if (pos >= line.size() || line[pos] != ' ') return fail(line_no, line, "no type");
          const std::string type(line.substr(pos + 1));
          if (type != "counter" && type != "gauge" && type != "histogram" && type != "summary" && type != "untyped") {
            return fail(line_no, line, "unknown type '" + type + "'");
          }
          if (parsed.types.count(name) > 0) return fail(line_no, line, "second TYPE");
          if (families_with_samples.count(name) > 0) return fail(line_no, line, "TYPE after samples");
          parsed.types[name] = type;
        }
      }
      continue;  // any other comment
    }

    ParsedSample sample;
    size_t pos = 0;
    if (!ReadName(line, &pos, true, &sample.name)) return fail(line_no, line, "bad sample name");
    if (pos < line.size() && line[pos] == '{') {
      ++pos;
      while (pos < line.size() && line[pos] != '}') {
        std::string label;
        if (!ReadName(line, &pos, false, &label)) return fail(line_no, line, "bad label name");
        if (line.substr(pos, 2) != "=\"") return fail(line_no, line, "expected =\" after label");
        pos += 2;
        std::string value;
        bool closed = false;
        while (pos < line.size()) {
          const char c = line[pos++];
          if (c == '"') {
            closed = true;
            break;
          }
          if (c == '\\') {
            if (pos >= line.size()) return fail(line_no, line, "dangling backslash");
            const char e = line[pos++];
            if (e == '\\')
              value.push_back('\\');
            else if (e == '"')
              value.push_back('"');
            else if (e == 'n')
              value.push_back('\n');
            else
              return fail(line_no, line, "bad escape");
          } else {
            value.push_back(c);
          }
        }
        if (!closed) return fail(line_no, line, "unterminated label value");
        if (!sample.labels.emplace(label, value).second) return fail(line_no, line, "repeated label");
        if (pos < line.size() && line[pos] == ',') ++pos;
      }
      if (pos >= line.size()) return fail(line_no, line, "unterminated label set");
      ++pos;  // '}'
    }
    if (pos >= line.size() || line[pos] != ' ') return fail(line_no, line, "no space before value");
    ++pos;
    const size_t value_end = line.find(' ', pos);
    const std::string_view value_text = line.substr(pos, value_end - pos);
    if (!ParseFloat(value_text, &sample.value)) return fail(line_no, line, "bad value");
    if (value_end != std::string_view::npos) {
      const std::string_view timestamp = line.substr(value_end + 1);
      if (timestamp.empty()) return fail(line_no, line, "trailing space");
      for (size_t i = 0; i < timestamp.size(); ++i) {
        const char c = timestamp[i];
        if (!((c >= '0' && c <= '9') || (i == 0 && c == '-'))) return fail(line_no, line, "bad timestamp");
      }
    }
    const std::string family = FamilyOf(sample.name, parsed.types);
    if (family.empty()) return fail(line_no, line, "sample without a TYPE line before it");
    families_with_samples.insert(family);
    parsed.samples.push_back(std::move(sample));
  }

  // Histograms: per label set (without le), buckets cumulative, +Inf last and == _count.
  for (const auto& [family, type] : parsed.types) {
    if (type != "histogram") continue;
    std::map<std::map<std::string, std::string>, std::vector<std::pair<double, double>>> buckets;
    for (const ParsedSample& s : parsed.samples) {
      if (s.name != family + "_bucket") continue;
      const auto le = s.labels.find("le");
      if (le == s.labels.end()) {
        *error = family + ": bucket without le";
        return std::nullopt;
      }
      double bound = 0;
      if (!ParseFloat(le->second, &bound)) {
        *error = family + ": bad le '" + le->second + "'";
        return std::nullopt;
      }
      auto key = s.labels;
      key.erase("le");
      buckets[key].emplace_back(bound, s.value);
    }
    for (const auto& [labels, list] : buckets) {
      for (size_t i = 1; i < list.size(); ++i) {
        if (!(list[i].first > list[i - 1].first) || list[i].second < list[i - 1].second) {
          *error = family + ": buckets not increasing and cumulative";
          return std::nullopt;
        }
      }
      if (list.empty() || !std::isinf(list.back().first)) {
        *error = family + ": no +Inf bucket";
        return std::nullopt;
      }
      const std::optional<double> count = parsed.Value(family + "_count", labels);
      if (!count || *count != list.back().second) {
        *error = family + ": _count differs from the +Inf bucket";
        return std::nullopt;
      }
      if (!parsed.Value(family + "_sum", labels)) {
        *error = family + ": no _sum";
        return std::nullopt;
      }
    }
  }
  return parsed;
}

}  // namespace seam::metrics_test
