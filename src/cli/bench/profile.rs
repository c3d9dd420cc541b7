//! `dqaas bench profile [--family dq|cds]`: an update part by part against the rate `gemm`
//! attains on its products, beside the anchor's whole update.

use super::{beside, cds_anchor, AnchorRun, Args, CliResult};
use dqaas::bench::anchor::UpdateShape;
use dqaas::bench::cds_profile::{cds_profile, CdsProfile};
use dqaas::bench::machine::Cpu;
use dqaas::bench::profile::{profile, Profile};
use dqaas::bench::CdsShapes;
use serde_json::{json, Value};

/// `bench profile`: the DQN family's episode-batch update pass by pass, beside PyTorch's whole update.
pub(super) fn dq(
    args: &Args,
    cpu: &Cpu,
    anchors: &AnchorRun,
    out: &mut Vec<String>,
    fields: &mut serde_json::Map<String, Value>,
) -> CliResult {
    let p = profile(args.seconds);
    let theirs = anchors.run(|a| {
        a.update(&[UpdateShape {
            episodes: 32,
            steps: 150,
            agents: 2,
            obs: 18,
            actions: 13,
            reps: 20,
        }])
    });
    out.extend(profile_table(&p, cpu));
    out.push(beside(
        "whole update vs PyTorch",
        p.update_ms,
        &theirs.as_ref().map(|v| v[0]).map_err(Clone::clone),
        "ms",
        2,
        false,
    ));
    fields.insert("profile".into(), profile_json(&p));
    Ok(())
}

/// The profile as text: shapes, the pass table, the products' rates.
fn profile_table(p: &Profile, cpu: &Cpu) -> Vec<String> {
    let s = &p.shapes;
    let dims: Vec<String> = s
        .layers
        .iter()
        .map(|l| format!("{} {}x{}", l.name, l.d_in, l.d_out))
        .collect();
    let mut out = vec![
        format!(
            "update of {} agents, {} rows each (32 episodes x 150 steps + next states), layers {} (output with the dueling combination folded in), one thread",
            s.agents,
            s.rows,
            dims.join(", ")
        ),
        String::new(),
        "| pass | FLOP (matmul + other) | time | GFLOP/s | share of gemm's rate on its products |".into(),
        "|---|---|---|---|---|".into(),
    ];
    let mflop = |f: f64| format!("{:.1} M", f / 1e6);
    for r in &p.passes {
        out.push(format!(
            "| {} | {} + {} | {:.2} ms | {:.1} | {} |",
            r.pass.name(),
            mflop(r.matmul_flop),
            mflop(r.other_flop),
            r.ms,
            r.gflops(),
            r.share_of_gemm()
                .map_or("-".into(), |x| format!("{:.0}%", 100.0 * x)),
        ));
    }
    let (mm, other): (f64, f64) = p.passes.iter().fold((0.0, 0.0), |(a, b), r| {
        (a + r.matmul_flop, b + r.other_flop)
    });
    let floor: f64 = p.passes.iter().map(|r| r.gemm_floor_ms).sum();
    out.push(format!(
        "| whole update | {} + {} | {:.2} ms | {:.1} | {:.0}% |",
        mflop(mm),
        mflop(other),
        p.update_ms,
        (mm + other) / p.update_ms / 1e6,
        100.0 * floor / p.update_ms
    ));
    out.push(String::new());
    out.push(format!(
        "| product (per agent) | m x k x n | burn matmul GFLOP/s | gemm GFLOP/s | dqaas kernels ({}) GFLOP/s |",
        dqaas::simd::level()
    ));
    out.push("|---|---|---|---|---|".into());
    for r in &p.products {
        let q = &r.product;
        out.push(format!(
            "| {} | {} x {} x {} | {:.1} | {:.1} | {:.1} |",
            q.label, q.m, q.k, q.n, r.burn_gflops, r.gemm_gflops, r.kernel_gflops
        ));
    }
    out.push(String::new());
    let peak = cpu.avx2_fma_peak_gflops();
    out.push(format!(
        "gemm on 512 x 512 x 512: {:.1} GFLOP/s; AVX2+FMA at 32 FLOP per cycle: {peak:.1} GFLOP/s at the nominal {:.0} MHz{}",
        p.square_gflops,
        cpu.mhz,
        if p.square_gflops > peak {
            " (the core runs above its nominal clock)"
        } else {
            ""
        },
    ));
    out
}

fn profile_json(p: &Profile) -> Value {
    json!({
        "agents": p.shapes.agents,
        "rows": p.shapes.rows,
        "update_ms": p.update_ms,
        "square_512_gemm_gflops": p.square_gflops,
        "passes": p.passes.iter().map(|r| json!({
            "pass": r.pass.name(), "matmul_flop": r.matmul_flop, "other_flop": r.other_flop,
            "ms": r.ms, "gflops": r.gflops(), "gemm_floor_ms": r.gemm_floor_ms,
            "share_of_gemm": r.share_of_gemm(),
        })).collect::<Vec<_>>(),
        "products": p.products.iter().map(|r| json!({
            "product": r.product.label, "m": r.product.m, "k": r.product.k, "n": r.product.n,
            "batch": r.product.batch, "burn_gflops": r.burn_gflops, "gemm_gflops": r.gemm_gflops,
            "kernel_gflops": r.kernel_gflops,
        })).collect::<Vec<_>>(),
    })
}

/// `bench profile --family cds`: the CDS update part by part at both football shapes, the
/// other calls of a job at the default schedule, and PyTorch's whole update beside ours.
pub(super) fn cds(
    args: &Args,
    anchors: &AnchorRun,
    out: &mut Vec<String>,
    fields: &mut serde_json::Map<String, Value>,
) -> CliResult {
    let ours: Vec<CdsProfile> = CdsShapes::ALL
        .iter()
        .map(|&s| cds_profile(s, args.seconds))
        .collect();
    let theirs = anchors.run(|a| a.cds(20));
    let mut rows = Vec::new();
    for (shapes, p) in CdsShapes::ALL.iter().zip(&ours) {
        let name = shapes.name();
        out.extend(cds_table(name, p));
        let anchor = cds_anchor(&theirs, name).map(|r| r.update_ms);
        out.push(beside(
            &format!("whole CDS update {name} vs PyTorch"),
            p.update_ms,
            &anchor,
            "ms",
            2,
            false,
        ));
        out.push(String::new());
        rows.push(cds_json(name, p));
    }
    fields.insert("profiles".into(), Value::Array(rows));
    Ok(())
}

/// One preset's profile as text: the update's parts, then a job's calls per update.
fn cds_table(name: &str, p: &CdsProfile) -> Vec<String> {
    let s = &p.sizes;
    let mut out = vec![
        format!(
            "CDS update {name}: {} agents, {} episodes x {} steps, obs {}, state {}, GRU {}, predictors {}, one thread",
            s.agents, s.episodes, s.steps, s.obs, s.state, s.hidden, s.predictor
        ),
        String::new(),
        "| part | time | share | matmul FLOP | its products at gemm's rate | time beyond that |".into(),
        "|---|---|---|---|---|---|".into(),
    ];
    for r in &p.passes {
        let (flop, floor) = if r.matmul_flop > 0.0 {
            (
                format!("{:.1} M", r.matmul_flop / 1e6),
                format!("{:.2} ms", r.gemm_floor_ms),
            )
        } else {
            ("-".into(), "-".into())
        };
        out.push(format!(
            "| {} | {:.2} ms | {:.0}% | {flop} | {floor} | {:.2} ms |",
            r.pass.name(),
            r.ms,
            100.0 * r.ms / p.update_ms,
            r.ms - r.gemm_floor_ms
        ));
    }
    let flop: f64 = p.passes.iter().map(|r| r.matmul_flop).sum();
    let floor: f64 = p.passes.iter().map(|r| r.gemm_floor_ms).sum();
    out.push(format!(
        "| whole update | {:.2} ms | 100% | {:.1} M | {floor:.2} ms | {:.2} ms |",
        p.update_ms,
        flop / 1e6,
        p.update_ms - floor
    ));
    let [acting, update, predictors] = p.per_update_ms();
    let all = acting + update + predictors;
    out.push(String::new());
    out.push(format!(
        "a job's calls per update at the default schedule: acting {acting:.2} ms ({:.1} steps of 8 episodes at {:.3} ms), update {update:.2} ms, predictors {predictors:.2} ms ({:.1} minibatches at {:.2} ms); shares {:.0}% / {:.0}% / {:.0}%",
        p.acting_steps_per_update,
        p.acting_ms,
        p.predictor_steps_per_update,
        p.predictor_ms,
        100.0 * acting / all,
        100.0 * update / all,
        100.0 * predictors / all
    ));
    out
}

fn cds_json(name: &str, p: &CdsProfile) -> Value {
    let [acting, update, predictors] = p.per_update_ms();
    json!({
        "preset": name,
        "update_ms": p.update_ms,
        "acting_step_ms": p.acting_ms,
        "predictor_step_256_ms": p.predictor_ms,
        "per_update_ms": { "acting": acting, "update": update, "predictors": predictors },
        "passes": p.passes.iter().map(|r| json!({
            "pass": r.pass.name(), "ms": r.ms, "matmul_flop": r.matmul_flop,
            "gemm_floor_ms": r.gemm_floor_ms,
        })).collect::<Vec<_>>(),
        "products": p.products.iter().map(|r| json!({
            "product": r.product.label, "pass": r.product.pass.name(), "batch": r.product.batch,
            "m": r.product.m, "k": r.product.k, "n": r.product.n, "gemm_gflops": r.gemm_gflops,
            "kernel_gflops": r.kernel_gflops,
        })).collect::<Vec<_>>(),
    })
}
