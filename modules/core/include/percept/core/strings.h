// Small string helpers shared by the modules.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace percept {

// "%.17g": the shortest form COLMAP uses that round-trips a double.
std::string FormatDouble17(double v);
// A number for messages: iostream's default (6 significant digits), "inf"
// and "-inf" for infinities, "nan" for NaN.
std::string FormatNumber(double v);
// Levenshtein edit distance, for "did you mean" suggestions.
size_t EditDistance(std::string_view a, std::string_view b);
// The closest candidate within a distance that scales with the word's length,
// or "" when none is close.
std::string ClosestMatch(std::string_view word, const std::vector<std::string>& candidates);
std::string Join(const std::vector<std::string>& parts, std::string_view sep);
std::string ToLower(std::string s);
bool EndsWith(std::string_view s, std::string_view suffix);

}  // namespace percept
