#pragma once
// The PACS nodes this workstation knows and its own AE, kept in a small JSON
// file beside the recent-studies list ($XDG_CONFIG_HOME/motiontf, or
// ~/.config/motiontf):
//   {"local": {"aeTitle": "MOTIONTF", "port": 11112, "timeoutSeconds": 30},
//    "nodes": [{"name": "research", "aeTitle": "ORTHANC", "host": "pacs.example.org", "port": 4242}]}
#include "PacsClient.h"

#include <filesystem>
#include <vector>

namespace motiontf::dicom::net {

struct NodeConfig {
  LocalEntity local;
  std::vector<Node> nodes;
  const Node* find(const std::string& name) const;  // nullptr when unknown
};

std::filesystem::path defaultNodeConfigPath();
// A missing file is an empty configuration; a malformed one is a PacsError naming it.
NodeConfig loadNodeConfig(const std::filesystem::path& path = defaultNodeConfigPath());
void saveNodeConfig(const NodeConfig& config, const std::filesystem::path& path = defaultNodeConfigPath());

} // namespace motiontf::dicom::net
