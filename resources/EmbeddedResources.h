#pragma once
#include <map>
#include <optional>
#include <string>

namespace motiontf::resources {

// Every embedded file, keyed "scenes/clean.json" etc.
const std::map<std::string, std::string>& all();

inline std::optional<std::string> find(const std::string& key) {
  auto it = all().find(key);
  if (it == all().end()) return std::nullopt;
  return it->second;
}

} // namespace motiontf::resources
