#include "PacsNodes.h"

#include "AtomicFile.h"

#include <nlohmann/json.hpp>

#include <cstdlib>
#include <fstream>

namespace fs = std::filesystem;

namespace motiontf::dicom::net {

const Node* NodeConfig::find(const std::string& name) const {
  for (const auto& n : nodes)
    if (n.name == name) return &n;
  return nullptr;
}

fs::path defaultNodeConfigPath() {
  if (const char* x = std::getenv("XDG_CONFIG_HOME"); x && *x) return fs::path(x) / "motiontf" / "pacs-nodes.json";
  if (const char* h = std::getenv("HOME"); h && *h) return fs::path(h) / ".config" / "motiontf" / "pacs-nodes.json";
  return fs::path("pacs-nodes.json");
}

NodeConfig loadNodeConfig(const fs::path& path) {
  NodeConfig c;
  std::error_code ec;
  if (!fs::exists(path, ec)) return c;
  try {
    std::ifstream in(path);
    const auto j = nlohmann::json::parse(in);
    if (j.contains("local")) {
      const auto& l = j.at("local");
      c.local.aeTitle = l.value("aeTitle", c.local.aeTitle);
      c.local.port = l.value("port", c.local.port);
      c.local.timeoutSeconds = l.value("timeoutSeconds", c.local.timeoutSeconds);
    }
    for (const auto& n : j.value("nodes", nlohmann::json::array())) {
      Node node;
      node.name = n.at("name").get<std::string>();
      node.aeTitle = n.at("aeTitle").get<std::string>();
      node.host = n.value("host", node.host);
      node.port = n.value("port", node.port);
      c.nodes.push_back(node);
    }
  } catch (const std::exception& e) {
    throw PacsError(path.string() + " is not a valid PACS node list: " + e.what());
  }
  return c;
}

void saveNodeConfig(const NodeConfig& c, const fs::path& path) {
  nlohmann::json nodes = nlohmann::json::array();
  for (const auto& n : c.nodes) nodes.push_back({{"name", n.name}, {"aeTitle", n.aeTitle}, {"host", n.host}, {"port", n.port}});
  const nlohmann::json j = {{"local", {{"aeTitle", c.local.aeTitle}, {"port", c.local.port}, {"timeoutSeconds", c.local.timeoutSeconds}}},
                            {"nodes", nodes}};
  std::error_code ec;
  fs::create_directories(path.parent_path(), ec);
  writeFileAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp);
    out << j.dump(2) << '\n';
    return bool(out);
  });
}

} // namespace motiontf::dicom::net
