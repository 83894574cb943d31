//! The optimization stage: every cost the settings ask for, frame by frame
//! ([`super::static_opt`]) or over the whole cycle ([`super::cycle`]), with its warnings.

use super::static_opt::{Cost, CostChoice, SoResult, SoSettings, SoStatus, solve};
use crate::error::Result;
use crate::muscle::{MuscleGeometry, MuscleSettings};

/// What a whole-cycle solve needs besides the frames.
#[derive(Debug, Clone, Default)]
pub struct WholeCycle {
    /// The stride's period (s; None for a stance: free ends) and the joints a leg's problem
    /// must not wrap across.
    pub ends: super::cycle::Ends,
    /// EMG the EMG-informed mode tracks (empty: none mapped, or the mode off).
    pub tracked: Vec<super::cycle::TrackedChannel>,
}

/// The whole-cycle solve; when clarabel finds no solution of the whole cycle, the frames are
/// solved one by one instead and a warning says so (one bad frame does not sink the others).
/// The stage's and every stride's (`pipeline`) way to a whole-cycle solution.
#[allow(clippy::too_many_arguments)]
pub fn cycle_or_frames(
    ctx: &crate::context::Context,
    geo: &MuscleGeometry,
    motion: &crate::kinematics::Motion,
    dynamics: &crate::dynamics::inverse::Dynamics,
    cost: Cost,
    (s, ms): (&SoSettings, &MuscleSettings),
    whole: &WholeCycle,
    warnings: &mut Vec<crate::warning::Warning>,
) -> Result<SoResult> {
    use crate::context::Stage;
    use crate::warning::{Code, Warning};
    let tracked: &[super::cycle::TrackedChannel] = if s.emg_tracking() { &whole.tracked } else { &[] };
    if s.emg_tracking() && tracked.is_empty() {
        warnings.push(Warning::new(
            Stage::Optimization,
            Code::CycleSolveFallback,
            format!(
                "EMG-informed solve ({}): no EMG channel of this trial maps to the model's muscles; solved without EMG",
                cost.key()
            ),
        ));
    }
    // A solved whole cycle, or why not; a setting named wrongly (an unknown held-out
    // channel) or a cancellation is the user's and ends the stage.
    let attempt = |s: &SoSettings| -> Result<std::result::Result<SoResult, String>> {
        match super::cycle::solve(geo, motion, dynamics, cost, s, ms, whole.ends.clone(), tracked) {
            Ok(so) if so.frames.iter().all(|f| f.status.solved()) => Ok(Ok(so)),
            Ok(so) => Ok(Err(format!(
                "clarabel found no solution of the whole cycle ({})",
                so.cycle
                    .as_ref()
                    .map(|c| c.solver_status.to_string())
                    .unwrap_or_default()
            ))),
            Err(e @ (crate::error::Error::Setting { .. } | crate::error::Error::Cancelled)) => Err(e),
            Err(e) => Ok(Err(e.to_string())),
        }
    };
    let mut outcome = attempt(s)?;
    // CIAMS' power cones can stall where the same problem in second-order cones solves
    // (c3d-vicon-cgm24-walking: InsufficientProgress at iteration 39, twice): try that form
    // before giving up the whole cycle.
    if let (Err(why), Cost::Ciams, super::static_opt::CubicCone::Power) = (&outcome, cost, s.cubic_cone) {
        let soc = SoSettings {
            cubic_cone: super::static_opt::CubicCone::Soc,
            ..*s
        };
        if let Ok(so) = attempt(&soc)? {
            warnings.push(Warning::new(
                Stage::Optimization,
                Code::CycleSolveFallback,
                format!(
                    "whole-cycle solve (ciams): with power cones {why}; solved with second-order cones instead (cubic_cone = soc, the same problem)"
                ),
            ));
            outcome = Ok(so);
        }
    }
    let why = match outcome {
        Ok(so) => {
            if let Some((c, failed)) = so.cycle.as_ref().and_then(|c| c.failed_pass.map(|f| (c, f))) {
                warnings.push(Warning::new(
                    Stage::Optimization,
                    Code::CycleNotSettled,
                    format!(
                        "whole-cycle solve ({}): pass {} ended {failed} although the pass before it solved the same constraints (only the rate signs of the cost changed): a numerical failure; that last solved pass is reported, unsettled",
                        cost.key(),
                        c.passes
                    ),
                ));
            } else if let Some(c) = so.cycle.as_ref().filter(|c| !c.settled) {
                warnings.push(Warning::new(
                    Stage::Optimization,
                    Code::CycleNotSettled,
                    format!(
                        "whole-cycle solve ({}): the rate signs did not settle in {} passes ({} changed after the last, activations moving by up to {:.3}); the last pass is reported",
                        cost.key(),
                        c.passes,
                        c.sign_changes_last_pass,
                        c.activation_change_last_pass
                    ),
                ));
            }
            return Ok(so);
        }
        Err(why) => why,
    };
    warnings.push(Warning::new(
        Stage::Optimization,
        Code::CycleSolveFallback,
        format!(
            "whole-cycle solve ({}): {why}; the frames were solved one by one (static optimization) instead",
            cost.key()
        ),
    ));
    let message = format!("{} frame by frame", cost.key().to_uppercase());
    let mut prog = |done: usize, total: usize| ctx.tick(Stage::Optimization, done, total, 10, &message);
    solve(geo, motion, dynamics, cost, s, ms, &mut prog)
}

/// One cost's result with its run time.
#[derive(Debug, Clone)]
pub struct CostRun {
    pub result: SoResult,
    pub elapsed_ms: f64,
}

/// The optimization stage: every cost `s.cost` asks for, frame by frame (nothing, and a
/// warning, without inverse dynamics).
pub fn stage(
    ctx: &crate::context::Context,
    geo: &MuscleGeometry,
    motion: &crate::kinematics::Motion,
    dynamics: Option<&crate::dynamics::inverse::Dynamics>,
    (s, ms): (&SoSettings, &MuscleSettings),
    whole: &WholeCycle,
) -> Result<Vec<CostRun>> {
    use crate::context::Stage;
    use crate::warning::{Code, Warning};
    let mut warnings = Vec::new();
    let Some(dynamics) = dynamics else {
        if s.cost != CostChoice::None {
            warnings.push(Warning::new(
                Stage::Optimization,
                Code::OptimizationSkipped,
                "static optimization skipped: no inverse dynamics (no force data, or no subject mass)",
            ));
        }
        ctx.warn_all(warnings);
        return Ok(Vec::new());
    };
    let mut runs = Vec::new();
    for cost in s.cost.costs() {
        let t0 = std::time::Instant::now();
        let so = if s.whole_cycle() {
            ctx.report(
                Stage::Optimization,
                0,
                1,
                format!("{} over the whole cycle", cost.key().to_uppercase()),
            );
            cycle_or_frames(ctx, geo, motion, dynamics, cost, (s, ms), whole, &mut warnings)?
        } else {
            let message = format!("{} frame by frame", cost.key().to_uppercase());
            let mut prog = |done: usize, total: usize| ctx.tick(Stage::Optimization, done, total, 10, &message);
            solve(geo, motion, dynamics, cost, s, ms, &mut prog)?
        };
        let elapsed_ms = t0.elapsed().as_secs_f64() * 1e3;
        let (inf, fail) = (so.count(SoStatus::Infeasible), so.count(SoStatus::SolverFailure));
        let res = so.count(SoStatus::SolvedWithReserves);
        if inf + fail > 0 {
            warnings.push(Warning::new(
                Stage::Optimization,
                Code::OptimizationFailedFrames,
                format!(
                    "static optimization ({}): {inf} infeasible and {fail} failed frame(s) of {}; see so_status_{}.csv",
                    cost.key(),
                    so.frames.len(),
                    cost.key()
                ),
            ));
        }
        if res > 0 {
            warnings.push(Warning::new(
                Stage::Optimization,
                Code::ReservesNeeded,
                format!(
                    "static optimization ({}): {res} frame(s) needed reserve torques above {} N·m",
                    cost.key(),
                    s.reserve_threshold_nm
                ),
            ));
        }
        if let Some(t) = so.tendon.filter(|t| !t.converged) {
            warnings.push(Warning::new(
                Stage::Optimization,
                Code::TendonNotConverged,
                format!(
                    "static optimization ({}): compliant tendons did not settle in {} passes (last change {:.3} F0); the last pass is reported",
                    cost.key(),
                    t.passes,
                    t.largest_change_f0
                ),
            ));
        }
        ctx.report(Stage::Optimization, so.frames.len(), so.frames.len(), "done");
        runs.push(CostRun { result: so, elapsed_ms });
    }
    ctx.warn_all(warnings);
    Ok(runs)
}
