#include "freed_pieces.h"

#include <algorithm>
#include <cstdint>

namespace incise::scenarios {

std::vector<FreedPiece> removeFreedPieces(engine::Simulation& sim, double timeS,
                                          const std::function<bool(const Eigen::Vector3d&)>& reserved) {
  const engine::Solver* solver = sim.solver();
  if (!solver || solver->pinnedParticles().empty())
    return {};
  const engine::Cutter& cutter = sim.cutter();
  const std::vector<int> piece = cutter.pieceOfCells();
  const engine::BodyDef& body = sim.map().body();
  const int pieces = piece.empty() ? 0 : *std::max_element(piece.begin(), piece.end()) + 1;
  if (pieces <= 1 || piece.size() != body.cellCount())
    return {};
  std::vector<std::uint8_t> pinned(body.particleCount(), 0);
  for (std::uint32_t p : solver->pinnedParticles())
    if (p < pinned.size())
      pinned[p] = 1;
  std::vector<std::uint8_t> held(std::size_t(pieces), 0);
  std::vector<double> volume(std::size_t(pieces), 0.0);
  const std::vector<double>& cellVolume = sim.map().cellVolumes();
  double total = 0;
  for (std::uint32_t c = 0; c < piece.size(); ++c) {
    if (piece[c] < 0)
      continue;
    volume[std::size_t(piece[c])] += cellVolume[c];
    total += cellVolume[c];
    for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1] && !held[std::size_t(piece[c])]; ++k)
      held[std::size_t(piece[c])] = pinned[body.cellParticles[k]];
  }
  std::vector<double> reservedVolume(std::size_t(pieces), 0.0);
  if (reserved)
    for (std::uint32_t c = 0; c < piece.size(); ++c)
      if (piece[c] >= 0 && !held[std::size_t(piece[c])] && reserved(cutter.cellCentroid(c)))
        reservedVolume[std::size_t(piece[c])] += cellVolume[c];
  std::vector<FreedPiece> freed(static_cast<std::size_t>(pieces));
  std::vector<std::uint32_t> doomed;
  for (std::uint32_t c = 0; c < piece.size(); ++c) {
    if (piece[c] < 0)
      continue;
    const std::size_t p = std::size_t(piece[c]);
    if (held[p] || 2 * volume[p] >= total)
      continue;
    doomed.push_back(c);
    FreedPiece& f = freed[p];
    f.timeS = timeS;
    f.inExcision = 2 * reservedVolume[p] > volume[p];
    ++f.cells;
    f.volumeMm3 += cellVolume[c];
    f.massG += sim.map().materials()[sim.map().cellTissues()[c]].density * cellVolume[c];
  }
  if (doomed.empty())
    return {};
  sim.excise(doomed);
  freed.erase(std::remove_if(freed.begin(), freed.end(), [](const FreedPiece& f) { return f.cells == 0; }),
              freed.end());
  return freed;
}

} // namespace incise::scenarios
