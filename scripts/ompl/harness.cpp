// OMPL reference harness for case study D (paper section 8, Table 11).
//
// Runs the real OMPL 1.5 planners (Debian's libompl-dev) on the environments written by
// gen_envs.py and prints one JSON line per run, in the format that compare.py reads and that
// lp's bench writes too. Every state validity check goes through one counting checker, so a
// run can be limited by wall time (the paper's 0.05 s) or by a number of state checks (lp's
// deterministic work budget), and the harness reports how many checks OMPL does in 0.05 s.
//
// Why it is shaped this way:
//  * One fresh StateSpace / SpaceInformation / ProblemDefinition / planner per run, created
//    after ompl::RNG::setSeed, so a checks-budget run is deterministic for a given seed.
//  * Parameters are set through Planner::params() under OMPL's own names (range,
//    rewire_factor, init_temperature, frontier_node_ratio, epsilon, samples_per_batch), so the
//    table below can be held against Table 11 and OMPL's docs; an unknown name is a hard error.
//  * RRT* Tunnel and RRT* Obstacle are not OMPL planners: they are OMPL's RRTstar with a
//    custom StateSampler installed on the state space (see TunnelSampler and BandSampler).
//  * The validity checker is a uniform grid over the discs; OMPL's DiscreteMotionValidator
//    calls it for every interpolated state of an edge at the validation resolution, so the
//    counter counts exactly what OMPL counts as state checks.
//  * Only what planners report is used: the intermediate-solution callback (RRTstar,
//    InformedRRTstar, BITstar) and, for LBTRRT which has no callback, its bestCost_ read
//    through a subclass at every termination-condition poll.
//  * OMPL 1.5.2's LBTRRT never sets the start motion's lower bound (`Motion::costLb_` has no
//    initialiser, LBTRRT.h:181, and LBTRRT::solve, LBTRRT.cpp:126-134, does not assign it),
//    and reads it for every node joined to the start (LBTRRT.cpp:207 and 313): its runs
//    depend on leftover heap memory (often a few thousand, sometimes NaN). The probe sets it
//    to 0, the value the algorithm means (the start is the lower-bound graph's source), at
//    the first termination-condition poll, which comes after the start motion exists and
//    before the first iteration; the value found there is written as `start_lb_found`.
//    LP_OMPL_LBT_AS_SHIPPED=1 leaves it as OMPL does (those runs' impl: ompl-cpp-as-shipped).

#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/StateValidityChecker.h>
#include <ompl/base/objectives/MechanicalWorkOptimizationObjective.h>
#include <ompl/base/objectives/PathLengthOptimizationObjective.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/config.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/planners/est/EST.h>
#include <ompl/geometric/planners/informedtrees/BITstar.h>
#include <ompl/geometric/planners/rrt/InformedRRTstar.h>
#include <ompl/geometric/planners/rrt/LBTRRT.h>
#include <ompl/geometric/planners/rrt/RRT.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/geometric/planners/rrt/TRRT.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <ctime>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace ob = ompl::base;
namespace og = ompl::geometric;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

// ---------------------------------------------------------------------------------------------
// Environments

struct Disc
{
    double x, y, r;
};

struct Env
{
    int id;
    std::vector<Disc> discs;
};

struct Problem
{
    double lo[2], hi[2];
    double start[2], goal[2];
    double resolution;
    std::vector<Env> envs;
};

/// Uniform grid over the bounds; each cell lists the discs that touch it, and a cell that lies
/// entirely inside one disc is marked blocked. A point is free iff it is strictly outside
/// every disc (|p - c| > r) and inside the bounds.
class DiscGrid
{
public:
    DiscGrid(const Problem &p, const Env &e, int cellsPerSide = 64)
      : discs_(e.discs), n_(cellsPerSide)
    {
        for (int k = 0; k < 2; ++k)
        {
            lo_[k] = p.lo[k];
            hi_[k] = p.hi[k];
            cell_[k] = (hi_[k] - lo_[k]) / n_;
        }
        std::vector<std::vector<std::uint32_t>> lists(n_ * n_);
        blocked_.assign(n_ * n_, 0);
        for (std::uint32_t i = 0; i < discs_.size(); ++i)
        {
            const Disc &d = discs_[i];
            int x0 = cellIndex(d.x - d.r, 0), x1 = cellIndex(d.x + d.r, 0);
            int y0 = cellIndex(d.y - d.r, 1), y1 = cellIndex(d.y + d.r, 1);
            for (int cy = y0; cy <= y1; ++cy)
                for (int cx = x0; cx <= x1; ++cx)
                {
                    double ax = lo_[0] + cx * cell_[0], bx = ax + cell_[0];
                    double ay = lo_[1] + cy * cell_[1], by = ay + cell_[1];
                    // nearest point of the cell to the centre
                    double nx = std::clamp(d.x, ax, bx), ny = std::clamp(d.y, ay, by);
                    if ((nx - d.x) * (nx - d.x) + (ny - d.y) * (ny - d.y) > d.r * d.r)
                        continue;
                    // farthest corner inside the disc -> whole cell blocked
                    double fx = std::max(std::abs(ax - d.x), std::abs(bx - d.x));
                    double fy = std::max(std::abs(ay - d.y), std::abs(by - d.y));
                    if (fx * fx + fy * fy <= d.r * d.r)
                        blocked_[cy * n_ + cx] = 1;
                    lists[cy * n_ + cx].push_back(i);
                }
        }
        offsets_.push_back(0);
        for (auto &l : lists)
        {
            items_.insert(items_.end(), l.begin(), l.end());
            offsets_.push_back(static_cast<std::uint32_t>(items_.size()));
        }
    }

    bool isFree(double x, double y) const
    {
        if (x < lo_[0] || x > hi_[0] || y < lo_[1] || y > hi_[1])
            return false;
        int c = cellIndex(y, 1) * n_ + cellIndex(x, 0);
        if (blocked_[c])
            return false;
        for (std::uint32_t k = offsets_[c]; k < offsets_[c + 1]; ++k)
        {
            const Disc &d = discs_[items_[k]];
            double dx = x - d.x, dy = y - d.y;
            if (dx * dx + dy * dy <= d.r * d.r)
                return false;
        }
        return true;
    }

    /// Exact test (not counted, not used by planners): does the segment a-b stay strictly
    /// outside every disc? Used to report whether a returned path is really collision free
    /// between OMPL's interpolated states.
    bool segmentClear(const double *a, const double *b) const
    {
        double vx = b[0] - a[0], vy = b[1] - a[1];
        double vv = vx * vx + vy * vy;
        for (const Disc &d : discs_)
        {
            double t = vv > 0 ? ((d.x - a[0]) * vx + (d.y - a[1]) * vy) / vv : 0.0;
            t = std::clamp(t, 0.0, 1.0);
            double px = a[0] + t * vx - d.x, py = a[1] + t * vy - d.y;
            if (px * px + py * py <= d.r * d.r)
                return false;
        }
        return true;
    }

    const std::vector<Disc> &discs() const
    {
        return discs_;
    }

private:
    int cellIndex(double v, int k) const
    {
        int c = static_cast<int>((v - lo_[k]) / cell_[k]);
        return std::clamp(c, 0, n_ - 1);
    }

    std::vector<Disc> discs_;
    int n_;
    double lo_[2], hi_[2], cell_[2];
    std::vector<std::uint32_t> offsets_, items_;
    std::vector<std::uint8_t> blocked_;
};

/// The only validity checker: counts every call (OMPL's motion validator calls it once per
/// interpolated state; samplers of BITstar call it once per sample).
class CountingDiscChecker : public ob::StateValidityChecker
{
public:
    CountingDiscChecker(const ob::SpaceInformationPtr &si, std::shared_ptr<const DiscGrid> grid)
      : ob::StateValidityChecker(si), grid_(std::move(grid))
    {
    }
    bool isValid(const ob::State *state) const override
    {
        ++count;
        const double *v = state->as<ob::RealVectorStateSpace::StateType>()->values;
        return grid_->isFree(v[0], v[1]);
    }
    mutable std::uint64_t count = 0;

private:
    std::shared_ptr<const DiscGrid> grid_;
};

// ---------------------------------------------------------------------------------------------
// Samplers for the two RRT* variants that are not in OMPL

/// RRT* Tunnel: every uniform sample is drawn uniformly from the tunnel, the set of points
/// within half_width of the straight start-goal segment, intersected with the bounds (drawn by
/// rejection from the tunnel's bounding box). For case D's horizontal segment that spans the
/// whole width this is the rectangle [0,2000] x [1000-w, 1000+w]. Goal biasing (RRTstar's
/// goal_bias 0.05) is unchanged.
class TunnelSampler : public ob::RealVectorStateSampler
{
public:
    TunnelSampler(const ob::StateSpace *space, const Problem &p, double halfWidth)
      : ob::RealVectorStateSampler(space), w_(halfWidth)
    {
        for (int k = 0; k < 2; ++k)
        {
            a_[k] = p.start[k];
            b_[k] = p.goal[k];
            boxLo_[k] = std::max(p.lo[k], std::min(a_[k], b_[k]) - w_);
            boxHi_[k] = std::min(p.hi[k], std::max(a_[k], b_[k]) + w_);
        }
    }
    void sampleUniform(ob::State *state) override
    {
        double *v = state->as<ob::RealVectorStateSpace::StateType>()->values;
        double vx = b_[0] - a_[0], vy = b_[1] - a_[1], vv = vx * vx + vy * vy;
        for (;;)
        {
            double x = rng_.uniformReal(boxLo_[0], boxHi_[0]);
            double y = rng_.uniformReal(boxLo_[1], boxHi_[1]);
            double t = vv > 0 ? std::clamp(((x - a_[0]) * vx + (y - a_[1]) * vy) / vv, 0.0, 1.0) : 0.0;
            double dx = x - (a_[0] + t * vx), dy = y - (a_[1] + t * vy);
            if (dx * dx + dy * dy <= w_ * w_)
            {
                v[0] = x;
                v[1] = y;
                return;
            }
        }
    }

private:
    double w_, a_[2], b_[2], boxLo_[2], boxHi_[2];
};

/// RRT* Obstacle: every uniform sample is drawn uniformly from the obstacle band, the free
/// points within `threshold` of some disc boundary (0 < |p - c| - r <= threshold), inside the
/// bounds. Exact sampler: pick a disc with probability proportional to its annulus area, draw
/// uniformly in the annulus, reject points outside the bounds or inside a disc, and accept with
/// probability 1/m where m is the number of annuli containing the point (so overlapping bands
/// are not over-sampled). After 10000 rejections it falls back to a uniform sample. The disc
/// tests here use the geometry directly and are NOT counted as state checks.
class BandSampler : public ob::RealVectorStateSampler
{
public:
    BandSampler(const ob::StateSpace *space, const Problem &p, std::shared_ptr<const DiscGrid> grid,
                double threshold)
      : ob::RealVectorStateSampler(space), grid_(std::move(grid)), t_(threshold)
    {
        for (int k = 0; k < 2; ++k)
        {
            lo_[k] = p.lo[k];
            hi_[k] = p.hi[k];
        }
        double acc = 0;
        for (const Disc &d : grid_->discs())
        {
            acc += (d.r + t_) * (d.r + t_) - d.r * d.r;
            cum_.push_back(acc);
        }
    }
    void sampleUniform(ob::State *state) override
    {
        double *v = state->as<ob::RealVectorStateSpace::StateType>()->values;
        const auto &ds = grid_->discs();
        for (int tries = 0; tries < 10000 && !ds.empty(); ++tries)
        {
            double u = rng_.uniformReal(0.0, cum_.back());
            std::size_t i = std::upper_bound(cum_.begin(), cum_.end(), u) - cum_.begin();
            if (i >= ds.size())
                i = ds.size() - 1;
            const Disc &d = ds[i];
            double rho = std::sqrt(d.r * d.r + rng_.uniform01() * ((d.r + t_) * (d.r + t_) - d.r * d.r));
            double th = rng_.uniformReal(0.0, 2.0 * M_PI);
            double x = d.x + rho * std::cos(th), y = d.y + rho * std::sin(th);
            if (x < lo_[0] || x > hi_[0] || y < lo_[1] || y > hi_[1] || !grid_->isFree(x, y))
                continue;
            int m = 0;
            for (const Disc &e : ds)
            {
                double dx = x - e.x, dy = y - e.y;
                if (dx * dx + dy * dy <= (e.r + t_) * (e.r + t_))
                    ++m;
            }
            if (m <= 1 || rng_.uniform01() * m < 1.0)
            {
                v[0] = x;
                v[1] = y;
                return;
            }
        }
        ob::RealVectorStateSampler::sampleUniform(state);
    }

private:
    std::shared_ptr<const DiscGrid> grid_;
    double t_, lo_[2], hi_[2];
    std::vector<double> cum_;
};

// ---------------------------------------------------------------------------------------------
// LBTRRT exposes its best cost only as a progress-property string; read the member instead.
class LBTRRTProbe : public og::LBTRRT
{
public:
    using og::LBTRRT::LBTRRT;
    double best() const
    {
        return bestCost_;
    }
    // The start motion's lower bound as found (uninitialised in OMPL 1.5.2), then set to 0.
    double zeroStartLowerBound()
    {
        if (idToMotionMap_.empty())
            return std::nan("");
        double found = idToMotionMap_[0]->costLb_;
        idToMotionMap_[0]->costLb_ = 0.0;
        return found;
    }
};

// ---------------------------------------------------------------------------------------------
// Table 11

struct PlannerConfig
{
    std::string family;  // RRT, RRTConnect, EST, TRRT, LBTRRT, RRTstar, InformedRRTstar,
                         // RRTstarTunnel, RRTstarObstacle, BITstar
    int config;          // 1..10
    int elementId;       // 0..99, Table 11 order
    std::vector<std::pair<std::string, std::string>> params;  // OMPL names
    double tunnel = 0, threshold = 0;
};

static std::string num(double v)
{
    std::ostringstream s;
    s.precision(10);
    s << v;
    return s.str();
}

static std::vector<PlannerConfig> table11()
{
    const double rangeStep[10] = {200, 400, 600, 800, 1000, 1200, 1400, 1600, 1800, 2000};
    const double trrtRange[10] = {200, 2000, 200, 200, 200, 200, 2000, 2000, 2000, 2000};
    const double trrtTemp[10] = {2, 2, 0.1, 0.1, 10, 10, 0.1, 0.1, 10, 10};
    const double trrtRho[10] = {0.1, 0.1, 0.01, 1, 0.01, 1, 0.01, 1, 0.01, 0.01};
    const double optRange[10] = {2000, 200, 200, 200, 1000, 1000, 1000, 2000, 2000, 2000};
    const double lbtEps[10] = {0.4, 0.005, 0.05, 0.5, 0.005, 0.05, 0.5, 0.005, 0.05, 0.5};
    const double gamma[10] = {1, 1, 3, 10, 1, 3, 10, 1, 3, 10};
    const double tunnel[10] = {200, 200, 50, 500, 50, 500, 50, 500, 50, 500};
    const double thresh[10] = {55, 55, 30, 90, 30, 90, 30, 90, 30, 90};
    const double spb[10] = {4000, 100, 100, 100, 1000, 1000, 1000, 8000, 8000, 8000};

    std::vector<PlannerConfig> out;
    const char *families[10] = {"RRT",     "RRTConnect",      "EST",           "TRRT",            "LBTRRT",
                                "RRTstar", "InformedRRTstar", "RRTstarTunnel", "RRTstarObstacle", "BITstar"};
    for (int f = 0; f < 10; ++f)
        for (int c = 0; c < 10; ++c)
        {
            PlannerConfig pc;
            pc.family = families[f];
            pc.config = c + 1;
            pc.elementId = f * 10 + c;
            const std::string fam = pc.family;
            if (fam == "RRT" || fam == "RRTConnect" || fam == "EST")
                pc.params = {{"range", num(rangeStep[c])}};
            else if (fam == "TRRT")
                pc.params = {{"range", num(trrtRange[c])},
                             {"init_temperature", num(trrtTemp[c])},
                             {"frontier_node_ratio", num(trrtRho[c])}};
            else if (fam == "LBTRRT")
                pc.params = {{"range", num(optRange[c])}, {"epsilon", num(lbtEps[c])}};
            else if (fam == "RRTstar" || fam == "RRTstarTunnel" || fam == "RRTstarObstacle")
                pc.params = {{"range", num(optRange[c])}, {"rewire_factor", num(gamma[c])}};
            else if (fam == "InformedRRTstar")
                pc.params = {{"rewire_factor", num(c + 1.0)}};
            else if (fam == "BITstar")
                pc.params = {{"samples_per_batch", num(spb[c])}, {"rewire_factor", num(gamma[c])}};
            if (fam == "RRTstarTunnel")
                pc.tunnel = tunnel[c];
            if (fam == "RRTstarObstacle")
                pc.threshold = thresh[c];
            out.push_back(pc);
        }
    return out;
}

// ---------------------------------------------------------------------------------------------
// One run

struct RunSpec
{
    const Problem *problem;
    const Env *env;
    std::shared_ptr<const DiscGrid> grid;
    const PlannerConfig *pc;
    int seed;
    bool timeMode;          // true: wall-clock budget; false: state-check budget
    double budgetSeconds;   // time mode
    std::uint64_t budgetChecks;  // checks mode
    double capSeconds;      // checks mode: safety cap on wall time
    std::string trrtObjective;  // "length" or "mechanical"
};

/// CPU time of this thread: cpu_s well below time_s means the run was descheduled (a loaded
/// machine), which contaminates a wall-clock measurement.
static double threadCpuSeconds()
{
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static std::string loadavg()
{
    std::ifstream f("/proc/loadavg");
    std::string a, b, c;
    f >> a >> b >> c;
    return a + " " + b + " " + c;
}

static std::uint32_t rngSeedFor(int seed, int elementId, int envId)
{
    return static_cast<std::uint32_t>(1 + (static_cast<std::uint64_t>(seed) * 100 + elementId) * 100000 + envId);
}

static json runOnce(const RunSpec &rs)
{
    const Problem &P = *rs.problem;
    const PlannerConfig &pc = *rs.pc;
    const std::uint32_t rngSeed = rngSeedFor(rs.seed, pc.elementId, rs.env->id);
    ompl::RNG::setSeed(rngSeed);

    auto space = std::make_shared<ob::RealVectorStateSpace>(2);
    ob::RealVectorBounds bounds(2);
    for (int k = 0; k < 2; ++k)
    {
        bounds.setLow(k, P.lo[k]);
        bounds.setHigh(k, P.hi[k]);
    }
    space->setBounds(bounds);
    if (pc.family == "RRTstarTunnel")
    {
        double w = pc.tunnel;
        space->setStateSamplerAllocator([&P, w](const ob::StateSpace *s) -> ob::StateSamplerPtr
                                        { return std::make_shared<TunnelSampler>(s, P, w); });
    }
    else if (pc.family == "RRTstarObstacle")
    {
        double t = pc.threshold;
        auto grid = rs.grid;
        space->setStateSamplerAllocator([&P, grid, t](const ob::StateSpace *s) -> ob::StateSamplerPtr
                                        { return std::make_shared<BandSampler>(s, P, grid, t); });
    }

    auto si = std::make_shared<ob::SpaceInformation>(space);
    auto checker = std::make_shared<CountingDiscChecker>(si, rs.grid);
    si->setStateValidityChecker(checker);
    si->setStateValidityCheckingResolution(P.resolution);
    si->setup();

    auto pdef = std::make_shared<ob::ProblemDefinition>(si);
    ob::ScopedState<ob::RealVectorStateSpace> start(space), goal(space);
    start[0] = P.start[0];
    start[1] = P.start[1];
    goal[0] = P.goal[0];
    goal[1] = P.goal[1];
    pdef->setStartAndGoalStates(start, goal);
    if (pc.family == "TRRT" && rs.trrtObjective == "mechanical")
        ;  // no objective: OMPL's TRRT then uses MechanicalWorkOptimizationObjective
    else
        pdef->setOptimizationObjective(std::make_shared<ob::PathLengthOptimizationObjective>(si));

    // progress: (checks, time, best length)
    struct Point
    {
        std::uint64_t checks;
        double t;
        double cost;
    };
    std::vector<Point> progress;
    Clock::time_point t0;
    CountingDiscChecker *cnt = checker.get();
    pdef->setIntermediateSolutionCallback(
        [&](const ob::Planner *, const std::vector<const ob::State *> &, const ob::Cost cost)
        {
            double t = std::chrono::duration<double>(Clock::now() - t0).count();
            if (progress.empty() || cost.value() < progress.back().cost)
                progress.push_back({cnt->count, t, cost.value()});
        });

    ob::PlannerPtr planner;
    LBTRRTProbe *lbt = nullptr;
    const std::string &fam = pc.family;
    if (fam == "RRT")
        planner = std::make_shared<og::RRT>(si);
    else if (fam == "RRTConnect")
        planner = std::make_shared<og::RRTConnect>(si);
    else if (fam == "EST")
        planner = std::make_shared<og::EST>(si);
    else if (fam == "TRRT")
        planner = std::make_shared<og::TRRT>(si);
    else if (fam == "LBTRRT")
    {
        auto p = std::make_shared<LBTRRTProbe>(si);
        lbt = p.get();
        planner = p;
    }
    else if (fam == "RRTstar" || fam == "RRTstarTunnel" || fam == "RRTstarObstacle")
        planner = std::make_shared<og::RRTstar>(si);
    else if (fam == "InformedRRTstar")
        planner = std::make_shared<og::InformedRRTstar>(si);
    else if (fam == "BITstar")
        planner = std::make_shared<og::BITstar>(si);
    else
        throw std::runtime_error("unknown family " + fam);
    for (const auto &kv : pc.params)
        if (!planner->params().setParam(kv.first, kv.second))
            throw std::runtime_error("OMPL " + planner->getName() + " rejected parameter " + kv.first + "=" +
                                     kv.second);
    planner->setProblemDefinition(pdef);
    planner->setup();

    // what OMPL ended up using (range may be self-configured, e.g. InformedRRTstar)
    json used = json::object();
    {
        std::map<std::string, std::string> all;
        planner->params().getParams(all);
        for (const char *k : {"range", "rewire_factor", "goal_bias", "init_temperature", "temp_change_factor",
                              "frontier_threshold", "frontier_node_ratio", "epsilon", "samples_per_batch",
                              "use_k_nearest", "delay_collision_checking"})
            if (all.count(k))
                used[k] = all[k];
    }

    cnt->count = 0;
    const std::uint64_t K = rs.budgetChecks;
    const double cap = rs.capSeconds;
    bool capped = false;
    double lbtLast = std::numeric_limits<double>::infinity();
    bool lbtStartSeen = false;
    double lbtStartFound = std::nan("");
    const bool lbtAsShipped = std::getenv("LP_OMPL_LBT_AS_SHIPPED") != nullptr &&
                              std::string(std::getenv("LP_OMPL_LBT_AS_SHIPPED")) == "1";
    Clock::time_point deadline;
    double cpu0 = threadCpuSeconds();
    t0 = Clock::now();
    deadline = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(rs.budgetSeconds));
    ob::PlannerTerminationCondition ptc(
        [&]() -> bool
        {
            Clock::time_point now = Clock::now();
            if (lbt)
            {
                if (!lbtStartSeen)
                {
                    lbtStartSeen = true;
                    lbtStartFound = lbtAsShipped ? std::nan("") : lbt->zeroStartLowerBound();
                }
                double b = lbt->best();
                if (b < lbtLast)
                {
                    lbtLast = b;
                    progress.push_back({cnt->count, std::chrono::duration<double>(now - t0).count(), b});
                }
            }
            if (rs.timeMode)
                return now >= deadline;
            if (cnt->count >= K)
                return true;
            if (std::chrono::duration<double>(now - t0).count() > cap)
            {
                capped = true;
                return true;
            }
            return false;
        });
    ob::PlannerStatus status = planner->solve(ptc);
    double elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
    double cpu = threadCpuSeconds() - cpu0;
    std::uint64_t checks = cnt->count;

    bool exact = status == ob::PlannerStatus::EXACT_SOLUTION;
    bool approx = status == ob::PlannerStatus::APPROXIMATE_SOLUTION;
    json out;
    // LBT-RRT as shipped (uninitialised start lower bound) is a different implementation.
    out["impl"] = lbt && lbtAsShipped ? "ompl-cpp-as-shipped" : "ompl-cpp";
    out["ompl_version"] = std::to_string(OMPL_MAJOR_VERSION) + "." + std::to_string(OMPL_MINOR_VERSION) + "." +
                          std::to_string(OMPL_PATCH_VERSION);
    out["env_id"] = rs.env->id;
    out["planner"] = pc.family;
    out["config"] = pc.config;
    out["element_id"] = pc.elementId;
    out["seed"] = rs.seed;
    out["rng_seed"] = rngSeed;
    out["budget_kind"] = rs.timeMode ? "time" : "checks";
    if (rs.timeMode)
        out["budget"] = rs.budgetSeconds;
    else
        out["budget"] = K;
    out["status"] = status.asString();
    out["solved"] = exact;
    out["exact"] = exact;
    out["approximate"] = approx;
    out["length"] = nullptr;
    out["path_clear"] = nullptr;
    if (exact)
    {
        auto path = pdef->getSolutionPath()->as<og::PathGeometric>();
        out["length"] = path->length();
        out["path_states"] = path->getStateCount();
        bool clear = true;
        for (std::size_t i = 0; i + 1 < path->getStateCount(); ++i)
        {
            const double *a = path->getState(i)->as<ob::RealVectorStateSpace::StateType>()->values;
            const double *b = path->getState(i + 1)->as<ob::RealVectorStateSpace::StateType>()->values;
            clear = clear && rs.grid->segmentClear(a, b);
        }
        out["path_clear"] = clear;
        // planners without a progress report stop at their first solution
        if (progress.empty())
            progress.push_back({checks, elapsed, path->length()});
    }
    out["checks"] = checks;
    out["time_s"] = elapsed;
    out["cpu_s"] = cpu;
    out["checks_per_s"] = elapsed > 0 ? checks / elapsed : 0.0;
    out["capped"] = capped;
    out["first_solution_checks"] = nullptr;
    out["first_solution_time_s"] = nullptr;
    out["first_solution_length"] = nullptr;
    json prog = json::array();
    if (exact && !progress.empty())
    {
        out["first_solution_checks"] = progress.front().checks;
        out["first_solution_time_s"] = progress.front().t;
        out["first_solution_length"] = progress.front().cost;
        for (const Point &p : progress)
            prog.push_back({p.checks, p.cost});
    }
    out["progress"] = prog;
    if (lbt)
    {
        out["lbt_start_lb_zeroed"] = !lbtAsShipped;
        // JSON has no NaN: a NaN found (or not looked at) is written as null.
        if (std::isfinite(lbtStartFound))
            out["start_lb_found"] = lbtStartFound;
        else
            out["start_lb_found"] = nullptr;
    }
    if (pc.tunnel > 0)
        used["tunnel"] = num(pc.tunnel);
    if (pc.threshold > 0)
        used["threshold"] = num(pc.threshold);
    if (fam == "TRRT")
        used["objective"] = rs.trrtObjective;
    out["params"] = used;
    return out;
}

// ---------------------------------------------------------------------------------------------
// Command line

class FilteringHandler : public ompl::msg::OutputHandler
{
public:
    void log(const std::string &text, ompl::msg::LogLevel level, const char *filename, int line) override
    {
        // RNG::setSeed before every run is deliberate: it reseeds the seed generator, which is
        // all that is needed for per-run determinism; OMPL logs that as an error.
        if (text.find("Random number generation already started") != std::string::npos)
            return;
        // the same warning comes with every run of a planner (BIT*'s renaming to kBITstar...):
        // print each distinct message once
        if (!seen_.insert(text).second)
            return;
        std::cerr << (level >= ompl::msg::LOG_ERROR ? "OMPL error: " : "OMPL warning: ") << text << " ("
                  << filename << ":" << line << ")\n";
    }

private:
    std::set<std::string> seen_;
};

static Problem loadProblem(const std::string &path)
{
    std::ifstream f(path);
    if (!f)
        throw std::runtime_error("cannot open environments file " + path);
    json j = json::parse(f);
    Problem p;
    auto b = j.at("bounds");
    p.lo[0] = b.at(0);
    p.hi[0] = b.at(1);
    p.lo[1] = b.at(2);
    p.hi[1] = b.at(3);
    for (int k = 0; k < 2; ++k)
    {
        p.start[k] = j.at("start").at(k);
        p.goal[k] = j.at("goal").at(k);
    }
    p.resolution = j.value("resolution", 0.001);
    for (const auto &e : j.at("envs"))
    {
        Env env;
        env.id = e.at("env_id");
        for (const auto &d : e.at("discs"))
            env.discs.push_back({d.at(0), d.at(1), d.at(2)});
        p.envs.push_back(env);
    }
    return p;
}

static std::vector<std::string> split(const std::string &s, char sep)
{
    std::vector<std::string> out;
    std::stringstream ss(s);
    std::string item;
    while (std::getline(ss, item, sep))
        if (!item.empty())
            out.push_back(item);
    return out;
}

/// "3" -> 1..3 is NOT what this does: lists are explicit. "1,2,5" or ranges "0-9".
static std::vector<int> parseIntList(const std::string &s)
{
    std::vector<int> out;
    for (const auto &part : split(s, ','))
    {
        auto dash = part.find('-');
        if (dash != std::string::npos && dash > 0)
        {
            int a = std::stoi(part.substr(0, dash)), b = std::stoi(part.substr(dash + 1));
            for (int i = a; i <= b; ++i)
                out.push_back(i);
        }
        else
            out.push_back(std::stoi(part));
    }
    return out;
}

static void usage()
{
    std::cerr << "usage: ompl_harness --envs envs.json (--time SECONDS | --checks K[,K2,...])\n"
                 "         [--seeds 1,2,3] [--env-ids 0-49] [--families RRT,BITstar,...] [--configs 1-10]\n"
                 "         [--cap SECONDS] [--trrt-objective length|mechanical] [--out results.jsonl]\n"
                 "  --time 0.05     wall-clock budget per run (the paper's), records the checks done\n"
                 "  --checks 10000  budget of K state checks per run (one run per K listed)\n"
                 "  --cap 30        checks mode: stop a run after this many seconds (recorded as capped)\n";
}

int main(int argc, char **argv)
{
    std::string envsPath, outPath, families, configs = "1-10", envIds, seeds = "1", trrtObjective = "length";
    std::string checksList;
    double timeBudget = -1, cap = 30;
    for (int i = 1; i < argc; ++i)
    {
        std::string a = argv[i];
        auto next = [&]() -> std::string
        {
            if (i + 1 >= argc)
            {
                usage();
                throw std::runtime_error("missing value after " + a);
            }
            return argv[++i];
        };
        if (a == "--envs")
            envsPath = next();
        else if (a == "--time")
            timeBudget = std::stod(next());
        else if (a == "--checks")
            checksList = next();
        else if (a == "--seeds")
            seeds = next();
        else if (a == "--env-ids")
            envIds = next();
        else if (a == "--families")
            families = next();
        else if (a == "--configs")
            configs = next();
        else if (a == "--cap")
            cap = std::stod(next());
        else if (a == "--trrt-objective")
            trrtObjective = next();
        else if (a == "--out")
            outPath = next();
        else if (a == "-h" || a == "--help")
        {
            usage();
            return 0;
        }
        else
        {
            usage();
            std::cerr << "unknown argument " << a << "\n";
            return 2;
        }
    }
    if (envsPath.empty() || (timeBudget <= 0) == checksList.empty())
    {
        usage();
        std::cerr << "give --envs and exactly one of --time or --checks\n";
        return 2;
    }
    if (trrtObjective != "length" && trrtObjective != "mechanical")
    {
        std::cerr << "--trrt-objective must be length or mechanical, not " << trrtObjective << "\n";
        return 2;
    }

    FilteringHandler handler;
    ompl::msg::useOutputHandler(&handler);
    ompl::msg::setLogLevel(ompl::msg::LOG_WARN);

    Problem P = loadProblem(envsPath);
    std::vector<PlannerConfig> all = table11();
    std::vector<std::string> famList = split(families, ',');
    std::vector<int> cfgList = parseIntList(configs);
    std::vector<const PlannerConfig *> chosen;
    for (const auto &pc : all)
    {
        bool famOk = famList.empty() || std::find(famList.begin(), famList.end(), pc.family) != famList.end();
        bool cfgOk = std::find(cfgList.begin(), cfgList.end(), pc.config) != cfgList.end();
        if (famOk && cfgOk)
            chosen.push_back(&pc);
    }
    for (const auto &f : famList)
        if (std::none_of(all.begin(), all.end(), [&](const PlannerConfig &pc) { return pc.family == f; }))
        {
            std::cerr << "unknown family " << f << "\n";
            return 2;
        }
    std::vector<const Env *> envs;
    if (envIds.empty())
        for (const auto &e : P.envs)
            envs.push_back(&e);
    else
        for (int id : parseIntList(envIds))
        {
            auto it = std::find_if(P.envs.begin(), P.envs.end(), [&](const Env &e) { return e.id == id; });
            if (it == P.envs.end())
            {
                std::cerr << "no env_id " << id << " in " << envsPath << "\n";
                return 2;
            }
            envs.push_back(&*it);
        }
    std::vector<int> seedList = parseIntList(seeds);
    std::vector<std::uint64_t> budgets;
    for (const auto &s : split(checksList, ','))
        budgets.push_back(std::stoull(s));
    if (timeBudget > 0)
        budgets = {0};

    std::ostream *out = &std::cout;
    std::ofstream fout;
    if (!outPath.empty())
    {
        fout.open(outPath, std::ios::app);
        if (!fout)
            throw std::runtime_error("cannot open " + outPath);
        out = &fout;
    }

    // warm-up (not recorded): first run of a process pays for lazy initialisation
    {
        auto grid = std::make_shared<DiscGrid>(P, *envs.front());
        RunSpec w{&P, envs.front(), grid, &all[50], 1, true, 0.05, 0, cap, trrtObjective};
        runOnce(w);
    }

    auto tStart = Clock::now();
    std::size_t done = 0, total = envs.size() * chosen.size() * seedList.size() * budgets.size();
    for (const Env *env : envs)
    {
        auto grid = std::make_shared<DiscGrid>(P, *env);
        for (const PlannerConfig *pc : chosen)
            for (int seed : seedList)
                for (std::uint64_t K : budgets)
                {
                    RunSpec rs{&P, env, grid, pc, seed, timeBudget > 0, timeBudget, K, cap, trrtObjective};
                    json j = runOnce(rs);
                    *out << j.dump() << "\n";
                    ++done;
                }
        out->flush();
        double el = std::chrono::duration<double>(Clock::now() - tStart).count();
        std::cerr << "env " << env->id << ": " << done << "/" << total << " runs, " << el << " s, loadavg "
                  << loadavg() << "\n";
    }
    return 0;
}
