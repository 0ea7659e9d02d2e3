#pragma once
// `motiontf phantom SCENE --out DIR`: the phantom as a DICOM cine series plus
// its truth as MetaImage files readable by ITK:
//   DIR/dicom/IM*.dcm                  the cine (synthetic anonymous patient)
//   DIR/truth/displacement_tNN.mha     3-component float, mm, phase NN -> NN+1
//   DIR/truth/labels.mha               4D uint8 (0 background, 1 static, 2 myocardium, 3 blood)
//   DIR/truth/phantom.json             the scene, passes run, cavity volumes
// Everything is written under a hidden temporary beside DIR and renamed to DIR when complete.
#include "PhantomSimulator.h"

#include <filesystem>

namespace motiontf::phantom {

void writePhantom(const PhantomResult& phantom, const std::filesystem::path& outDir, Progress& progress = Progress::none());

} // namespace motiontf::phantom
