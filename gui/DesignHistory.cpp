#include "DesignHistory.h"

#include <stdexcept>

namespace motiontf::gui {

void DesignHistory::record(const tf::TfDesign& current) {
  undo_.push_back(current);
  if (undo_.size() > limit_) undo_.erase(undo_.begin());
  redo_.clear();
}

tf::TfDesign DesignHistory::undo(const tf::TfDesign& current) {
  if (undo_.empty()) throw std::logic_error("nothing to undo");
  redo_.push_back(current);
  tf::TfDesign back = std::move(undo_.back());
  undo_.pop_back();
  return back;
}

tf::TfDesign DesignHistory::redo(const tf::TfDesign& current) {
  if (redo_.empty()) throw std::logic_error("nothing to redo");
  undo_.push_back(current);
  tf::TfDesign again = std::move(redo_.back());
  redo_.pop_back();
  return again;
}

} // namespace motiontf::gui
