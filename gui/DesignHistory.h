#pragma once
// Undo and redo over one viewport's designs, without Qt: every recorded
// edit can be taken back and forth, at most `limit` steps back.
#include "TfDesign.h"

#include <cstddef>
#include <vector>

namespace motiontf::gui {

class DesignHistory {
public:
  explicit DesignHistory(std::size_t limit = 100) : limit_(limit) {}
  // `current` is being replaced by another design: it becomes the undo step; redo is forgotten.
  void record(const tf::TfDesign& current);
  bool canUndo() const { return !undo_.empty(); }
  bool canRedo() const { return !redo_.empty(); }
  // The design to go back (forward) to from `current`, which becomes the redo (undo) step.
  tf::TfDesign undo(const tf::TfDesign& current);
  tf::TfDesign redo(const tf::TfDesign& current);

private:
  std::size_t limit_;
  std::vector<tf::TfDesign> undo_, redo_;
};

} // namespace motiontf::gui
