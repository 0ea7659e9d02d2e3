// The phantom scene JSON: any text either becomes a scene whose canonical form
// reads back to the same scene, or is refused with a SceneError naming the source.
#include "Scene.h"

#include <cstdint>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace motiontf::phantom;
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const Scene scene = parseScene(text, "fuzz.json");
    if (parseScene(scene.canonicalJson, "again.json").canonicalJson != scene.canonicalJson) __builtin_trap();
  } catch (const SceneError& e) {
    if (std::string(e.what()).rfind("fuzz.json", 0) != 0) __builtin_trap();
  }
  return 0;
}
