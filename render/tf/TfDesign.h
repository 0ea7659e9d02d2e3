#pragma once
// A transfer-function design (paper §4): what drives colour and what drives
// opacity, each an Expression over I, gI, mu, gmu, ev; the opacity value goes
// through an editable piecewise-linear curve, the colour through a colour
// map. Saved as JSON with a version field; presets and colour maps are data
// files embedded from resources/presets and resources/colormaps.
#include "Expression.h"

#include <array>
#include <string>
#include <utility>
#include <vector>

namespace motiontf::tf {

// Piecewise-linear colour map over [0,1]; control points ascending in x.
class ColourMap {
public:
  ColourMap() = default;
  ColourMap(std::string name, std::vector<std::array<double, 4>> points);  // throws on bad points
  const std::string& name() const { return name_; }
  const std::vector<std::array<double, 4>>& points() const { return points_; }  // x, r, g, b
  Rgb at(double x) const;

private:
  std::string name_;
  std::vector<std::array<double, 4>> points_{{0, 0, 0, 0}, {1, 1, 1, 1}};
};

// The embedded maps: "rainbow", "red-green", "greyscale", "viridis".
std::vector<std::string> colourMapNames();
ColourMap colourMap(const std::string& name);   // throws std::invalid_argument naming the known maps

// Opacity as a function of the opacity expression's value (clamped to [0,1]).
class OpacityCurve {
public:
  OpacityCurve() = default;
  explicit OpacityCurve(std::vector<std::pair<double, double>> points);  // throws on bad points
  const std::vector<std::pair<double, double>>& points() const { return points_; }
  double at(double x) const;
  // Largest opacity over x in [lo, hi] (block skipping).
  double maxOver(double lo, double hi) const;

private:
  std::vector<std::pair<double, double>> points_{{0, 0}, {1, 1}};
};

struct TfDesign {
  static constexpr int kVersion = 1;
  std::string name = "intensity";
  std::string description;
  Expression colour = Expression::parse("lut(I)");
  Expression opacity = Expression::parse("I");
  ColourMap colourMap = tf::colourMap("greyscale");
  OpacityCurve curve;

  unsigned attributes() const { return colour.attributes() | opacity.attributes(); }
  bool usesMotion() const { return (attributes() & (UsesMu | UsesGMu | UsesEv)) != 0; }
  // Stable text of everything that changes the rendered image (kernel cache key).
  std::string key() const;
};

// JSON text <-> design. `source` names the file in messages. parseDesign
// throws std::invalid_argument: "SOURCE: opacity expression, character 3: ...".
TfDesign parseDesign(const std::string& json, const std::string& source);
std::string designToJson(const TfDesign& d);
TfDesign loadDesign(const std::string& path);                  // a file
void saveDesign(const TfDesign& d, const std::string& path);   // written to a temporary name, then renamed

// The embedded presets (every attribute combination of the paper's
// Figures 3, 8, 9, 10, 11), by file name without ".json".
std::vector<std::string> presetNames();
TfDesign preset(const std::string& name);

} // namespace motiontf::tf
