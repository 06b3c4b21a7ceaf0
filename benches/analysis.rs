//! Analysis-at-scale benches (`ecc_sim::analysis`) on the passive compass gait of
//! `scenarios/goswami.toml` at h = 1 ms: a basin block, a block of bifurcation values, rough-ground
//! rollouts, the step-to-step Markov chain on a small mesh, each on one thread and on every core
//! (the scaling). Numbers go in BENCHMARKS.md.
//!
//! `cargo bench --bench analysis -- --warm-up-time 1 --measurement-time 5`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ecc_sim::analysis::basin::{self, BasinConfig};
use ecc_sim::analysis::bifurcation::{self, BifurcationConfig, WalkerFamily, WalkerMap};
use ecc_sim::analysis::markov::{self, MarkovConfig};
use ecc_sim::analysis::terrain::{self, Ground, TerrainConfig};
use ecc_sim::analysis::{linspace, Control};
use ecc_sim::scenario::Scenario;
use ecc_sim::walker::WalkerModel;
use std::hint::black_box;

fn pools() -> Vec<(usize, rayon::ThreadPool)> {
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut v = vec![1];
    if all > 1 {
        v.push(all);
    }
    v.into_iter()
        .map(|n| (n, rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap()))
        .collect()
}

fn benches(c: &mut Criterion) {
    let s = Scenario::load(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/goswami.toml")).unwrap();
    let m = WalkerMap::new(s.clone()).unwrap();
    let cycle = bifurcation::attractor(&m, &BifurcationConfig::default(), &mut || false).unwrap();
    let x = cycle.points[0];
    // The basin target's grid (256 x 256 over x0 and dtheta1+ around the cycle), a 32 x 32 block
    // of it spread over the whole range: cells/s as the full map meets them.
    let n = 32;
    let cfg = BasinConfig {
        axes: [0, 1],
        xs: linspace("x", x[0] - 0.3, x[0] + 0.3, n).unwrap(),
        ys: linspace("y", x[1] - 0.6, x[1] + 0.6, n).unwrap(),
        fixed: None,
        max_steps: 30,
        conv_tol: 1e-3,
    };
    let family = WalkerFamily::new(s.clone(), "phi").unwrap();
    // The target's diagram: 400 values of the slope, 200 transient + 64 recorded steps each
    // (35 shrinking chunks: the heads in sequence beside the rest, in parallel), doublings not
    // located.
    let block = linspace("phi", 0.04, 0.09, 400).unwrap();
    let bcfg = BifurcationConfig {
        locate: false,
        ..BifurcationConfig::default()
    };
    let start = s.model.state_from_section(&x);
    let tcfg = TerrainConfig {
        ground: Ground::Slope,
        sigmas: vec![0.01],
        rollouts: 32,
        cap: 100,
        seed: 1,
        level: 0.95,
    };
    // The chain at sigma = 0.006 rad on 768 states (its pilot, 4000 steps, included): states/s.
    let mcfg = MarkovConfig {
        sigma: 0.006,
        nodes: [8, 6, 4, 4],
        ..MarkovConfig::default()
    };
    for (threads, pool) in pools() {
        let mut g = c.benchmark_group(format!("analysis/{threads}_threads"));
        g.sample_size(10);
        g.throughput(Throughput::Elements((n * n) as u64));
        g.bench_function("basin_goswami_32x32_cells", |b| {
            b.iter(|| {
                pool.install(|| basin::basin(&m, &cycle.points, black_box(&cfg), &Control::none()).unwrap())
            })
        });
        g.throughput(Throughput::Elements(block.len() as u64));
        g.bench_function("bifurcation_goswami_400_values_264_steps", |b| {
            b.iter(|| {
                pool.install(|| {
                    bifurcation::rows(&family, black_box(&block), &bcfg, &Control::none()).unwrap()
                })
            })
        });
        g.throughput(Throughput::Elements(u64::from(tcfg.rollouts)));
        g.bench_function("mfpt_goswami_32_rollouts_sigma_0.01_cap_100", |b| {
            b.iter(|| pool.install(|| terrain::mfpt(&s, &start, black_box(&tcfg), &Control::none()).unwrap()))
        });
        g.throughput(Throughput::Elements(mcfg.nodes.iter().product::<usize>() as u64));
        g.bench_function("markov_goswami_768_states_sigma_0.006", |b| {
            b.iter(|| {
                pool.install(|| markov::markov_mfpt(&s, &start, black_box(&mcfg), &Control::none()).unwrap())
            })
        });
        g.finish();
    }
}

criterion_group!(analysis, benches);
criterion_main!(analysis);
