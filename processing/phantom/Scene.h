#pragma once
// A phantom scene: grid, anatomy and the effects to simulate, as read from a
// JSON file (resources/scenes/*.json). Every key is checked: unknown keys,
// wrong types and out-of-range values are refused naming the key.
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace motiontf::phantom {

class SceneError : public std::runtime_error {
public:
  using std::runtime_error::runtime_error;
};

struct GridSpec {
  std::array<int, 3> size{256, 256, 12};
  std::array<double, 3> spacingMm{1.4, 1.4, 8.0};
  int phases = 25;
  double rrIntervalMs = 800;
};

struct LeftVentricleSpec {
  std::array<double, 3> centreOffsetMm{0, 0, -4};  // from the grid centre (LPS axes of the grid)
  double endocardialRadiusMm = 24;                  // in-plane cavity radius at end-diastole
  double endocardialHalfLengthMm = 38;              // cavity semi-axis along the long axis (z)
  double wallThicknessMm = 9;
  double baseAboveCentreMm = 30;                    // the base plane cuts the ellipsoids here
  double ejectionFraction = 0.6;                    // (EDV - ESV) / EDV
  double longitudinalShortening = 0.0;              // base-to-apex shortening at end-systole (fraction)
  double twistDeg = 0.0;                            // base rotation relative to apex at end-systole
  double bloodIntensity = 800;
  double myocardiumIntensity = 250;
  double endSystoleFraction = 0.35;                 // end-systole as a fraction of the R-R interval
};

struct RightVentricleSpec {
  double radiusMm = 30;          // RV cavity ellipsoid in-plane radius (crescent around the LV)
  double wallThicknessMm = 3;
  double bloodIntensity = 760;
  double myocardiumIntensity = 240;
};

struct DistractorSpec {
  std::string kind;              // chestWall | liver | spine
  double intensity = 0;
};

struct EffectSpec {
  std::string type;              // ricianNoise | strainIntensity | sliceProfile | breathingDrift | gatingJitter
  // ricianNoise
  std::optional<double> sigma, snr;
  // strainIntensity: relative intensity change per unit radial strain of myocardium
  double gain = 0.5;
  // sliceProfile
  double thicknessMm = 0;
  std::string shape = "gaussian";
  int samples = 7;
  // breathingDrift
  double amplitudeMm = 4;
  std::array<double, 3> direction{0, 0.3, 1};
  double breathsPerCycle = 0.2;
  bool perSliceBreathHold = true;
  // gatingJitter
  double sigmaMs = 0;
};

struct Scene {
  int version = 1;
  std::string name;
  std::string description;
  std::uint64_t seed = 1;
  GridSpec grid;
  LeftVentricleSpec leftVentricle;
  std::optional<RightVentricleSpec> rightVentricle;
  std::vector<DistractorSpec> distractors;
  std::vector<EffectSpec> effects;
  std::string canonicalJson;   // the scene as parsed, re-serialised (keys sorted): identity for caches


  const EffectSpec* effect(const std::string& type) const;
};

// `source` names the scene in messages ("scenes/clean.json").
Scene parseScene(const std::string& jsonText, const std::string& source);
// A file path, or the name of a built-in scene ("clean", "noisy", ...).
Scene loadScene(const std::string& pathOrName);
std::vector<std::string> builtInSceneNames();
const std::vector<std::string>& knownEffects();

} // namespace motiontf::phantom
