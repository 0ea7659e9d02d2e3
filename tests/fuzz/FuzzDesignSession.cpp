// The design and session JSON readers, which also read every design a session
// holds: any text either becomes a design / session that writes back and reads
// again to the same thing, or is refused with std::invalid_argument naming the source.
#include "SessionFile.h"
#include "TfDesign.h"

#include <cstdint>
#include <stdexcept>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace motiontf;
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const tf::TfDesign design = tf::parseDesign(text, "fuzz.json");
    const std::string again = tf::designToJson(design);
    if (tf::designToJson(tf::parseDesign(again, "again.json")) != again) __builtin_trap();
  } catch (const std::invalid_argument& e) {
    if (std::string(e.what()).rfind("fuzz.json", 0) != 0) __builtin_trap();
  }
  try {
    const gui::Session session = gui::parseSession(text, "fuzz.session");
    const std::string again = gui::sessionToJson(session);
    if (gui::sessionToJson(gui::parseSession(again, "again.session")) != again) __builtin_trap();
  } catch (const std::invalid_argument& e) {
    if (std::string(e.what()).rfind("fuzz.session", 0) != 0) __builtin_trap();
  }
  return 0;
}
