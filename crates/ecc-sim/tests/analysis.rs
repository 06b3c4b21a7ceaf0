//! The analyses at scale on the walkers: the compass gait's period doubling confirmed by the
//! twice-iterated map, basins, rough-terrain first-passage times, design maps; each the same
//! whatever the number of threads.

use ecc_sim::analysis::basin::{self, BasinConfig, Fate};
use ecc_sim::analysis::bifurcation::{
    self, BifurcationConfig, Chunking, OrbitConfig, RowStatus, StepMap, WalkerFamily, WalkerMap,
};
use ecc_sim::analysis::design::{self, CellStatus, DesignConfig};
use ecc_sim::analysis::period::Regime;
use ecc_sim::analysis::terrain::{self, Ground, TerrainConfig};
use ecc_sim::analysis::{linspace, Control, Study};
use ecc_sim::poincare::{self, GaitCriteria, PoincareConfig};
use ecc_sim::scenario::Scenario;
use ecc_sim::walker::WalkerModel;

fn goswami() -> Scenario {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/goswami.toml");
    Scenario::load(path).expect("scenarios/goswami.toml")
}

fn on(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap()
}

#[test]
fn the_goswami_gait_period_doubles_and_its_period2_orbit_is_a_fixed_point_of_the_twice_iterated_map() {
    let family = WalkerFamily::new(goswami(), "phi").unwrap();
    let values = linspace("phi", 0.07, 0.085, 16).unwrap();
    let cfg = BifurcationConfig {
        transient: 120,
        window: 32,
        ..Default::default()
    };
    let d = bifurcation::diagram(&family, &values, &cfg, &Control::none()).unwrap();
    assert!(d.complete);
    let periods: Vec<Option<u32>> = d.rows.iter().map(|r| r.status.period()).collect();
    assert_eq!(
        periods[0],
        Some(1),
        "{:?}",
        d.rows.iter().map(|r| &r.status).collect::<Vec<_>>()
    );
    assert!(periods.contains(&Some(2)), "{periods:?}");
    let db = d.doublings.iter().find(|x| x.k == 1).expect("a 1 -> 2 doubling");
    let v = db.value.expect("confirmed by the multiplier");
    assert!(
        db.multipliers.0 > -1.0 && db.multipliers.1 < -1.0 && (db.bracket.1 - db.bracket.0).abs() <= 1e-7
    );
    // Past it: the walk's period-2 points are a fixed point of F∘F (and not of F).
    let past = d
        .rows
        .iter()
        .find(|r| r.value > v && r.status.period() == Some(2))
        .unwrap();
    let m = WalkerMap::new(goswami().with_param("phi", past.value).unwrap()).unwrap();
    let x = past.points.last().unwrap().x_next;
    let o = bifurcation::periodic_orbit(&m, &x, 2, &OrbitConfig::default(), &mut || false).unwrap();
    let f1 = m.step(&o.points[0], &mut || false).unwrap().x_next;
    let f2 = m.step(&f1, &mut || false).unwrap().x_next;
    assert!(
        (f2 - o.points[0]).norm() < 1e-9,
        "F(F(x)) - x = {:e}",
        (f2 - o.points[0]).norm()
    );
    assert!((f1 - o.points[0]).norm() > 1e-3, "a true period 2: F(x) != x");
    assert!((f1 - o.points[1]).norm() < 1e-9);
    assert!(
        o.spectral_radius() < 1.0,
        "the period-2 orbit born there is stable"
    );
    // And the period-1 fixed point there (Newton from the orbit's midpoint) is unstable with a
    // multiplier below -1.
    let mid = 0.5 * (o.points[0] + o.points[1]);
    let p1 = bifurcation::periodic_orbit(&m, &mid, 1, &OrbitConfig::default(), &mut || false).unwrap();
    assert!(p1.most_negative_real().unwrap() < -1.0);
    // The same diagram on one thread and on three.
    assert_eq!(
        on(1).install(|| bifurcation::diagram(&family, &values[..6], &cfg, &Control::none())),
        on(3).install(|| bifurcation::diagram(&family, &values[..6], &cfg, &Control::none()))
    );
}

fn cycle_of(s: &Scenario) -> (WalkerMap<Scenario>, bifurcation::Orbit) {
    let m = WalkerMap::new(s.clone()).unwrap();
    let o = bifurcation::attractor(&m, &BifurcationConfig::default(), &mut || false).unwrap();
    (m, o)
}

#[test]
fn a_basin_cell_at_the_fixed_point_converges_and_one_far_away_falls() {
    let s = goswami();
    let (m, cycle) = cycle_of(&s);
    assert_eq!(cycle.k, 1);
    let c = cycle.points[0];
    let cfg = BasinConfig {
        axes: [0, 1],
        xs: vec![c[0], c[0] + 0.02, c[0] + 0.6],
        ys: vec![c[1], c[1] - 0.9],
        fixed: None,
        max_steps: 30,
        conv_tol: 1e-3,
    };
    let b = on(2)
        .install(|| basin::basin(&m, &cycle.points, &cfg, &Control::none()))
        .unwrap();
    assert!(b.complete);
    assert_eq!(b.cells[0], Fate::Converged { steps: 0 });
    assert!(
        matches!(b.cells[1], Fate::Converged { steps } if steps > 0),
        "{:?}",
        b.cells[1]
    );
    assert!(matches!(&b.cells[5], Fate::Fell { .. }), "{:?}", b.cells[5]);
    // Threads change nothing.
    let one = on(1)
        .install(|| basin::basin(&m, &cycle.points, &cfg, &Control::none()))
        .unwrap();
    assert_eq!(one, b);
}

/// The MFPT of the goswami gait on `ground` over three increasing sigmas (the first 0): no fall
/// within the cap at 0 (an unbounded MFPT), falls at the largest, the MFPT decreasing, and the
/// same table on 1 and 2 threads. Returns the settings and the table.
fn mfpt_falls_with_sigma(ground: Ground, sigmas: [f64; 3], seed: u64) -> (TerrainConfig, terrain::Terrain) {
    let s = goswami();
    let (_, cycle) = cycle_of(&s);
    let start = s.model().state_from_section(&cycle.points[0]);
    let cfg = TerrainConfig {
        ground,
        sigmas: sigmas.to_vec(),
        rollouts: 24,
        cap: 200,
        seed,
        level: 0.95,
    };
    let t = on(2)
        .install(|| terrain::mfpt(&s, &start, &cfg, &Control::none()))
        .unwrap();
    assert!(t.complete);
    assert_eq!(
        t.rows[0].falls, 0,
        "{ground:?}: never falls at sigma 0 within the cap"
    );
    assert!(t.rows[0].mfpt.mean.is_infinite());
    assert!(t.rows[2].falls > 0);
    let m: Vec<f64> = t.rows.iter().map(|r| r.mfpt.mean).collect();
    assert!(m[0] > m[1] && m[1] > m[2], "{ground:?}: {m:?}");
    assert_eq!(
        t,
        on(1)
            .install(|| terrain::mfpt(&s, &start, &cfg, &Control::none()))
            .unwrap()
    );
    (cfg, t)
}

#[test]
fn mfpt_is_unbounded_on_smooth_ground_and_falls_with_roughness() {
    mfpt_falls_with_sigma(Ground::Slope, [0.0, 0.01, 0.03], 7);
}

#[test]
fn a_design_map_of_ecc_finds_the_fig7_gait_and_marks_what_is_not_a_gait() {
    let s = Scenario::named("fig7").unwrap();
    let cfg = DesignConfig {
        px: "lambda".into(),
        xs: vec![0.2, 0.34],
        py: "mu".into(),
        ys: vec![10.0],
        warmup: 20,
        poincare: PoincareConfig::default(),
        gait: GaitCriteria::default(),
        mfpt: None,
    };
    let d = design::design_map(&s, &cfg, &Control::none()).unwrap();
    assert!(d.complete);
    let c = &d.cells[1];
    assert_eq!(c.status, CellStatus::Gait, "{c:?}");
    // The fig7 fixed point, as `fixed-point fig7` finds it.
    let fp = poincare::continued_fixed_point(
        s.model(),
        s.controller(),
        &PoincareConfig::default(),
        s.x0(),
        None,
        20,
    )
    .unwrap()
    .unwrap();
    assert!(
        (c.metrics.speed - fp.speed).abs() < 1e-9
            && (c.metrics.spectral_radius - fp.spectral_radius()).abs() < 1e-6
    );
    assert!(c.metrics.max_abs_u1 > 0.0 && c.metrics.cost_of_transport > 0.0);
    // Not a parameter: refused by name.
    let bad = DesignConfig {
        px: "nope".into(),
        ..cfg
    };
    assert!(design::design_map(&s, &bad, &Control::none())
        .unwrap_err()
        .to_string()
        .contains("nope"));
}

#[test]
fn the_regimes_of_the_passive_walker_on_gentle_slopes_are_period_1() {
    let family = WalkerFamily::new(goswami(), "phi").unwrap();
    let d = bifurcation::diagram(
        &family,
        &[0.04, 0.05, 0.06],
        &BifurcationConfig {
            transient: 100,
            window: 16,
            ..Default::default()
        },
        &Control::none(),
    )
    .unwrap();
    for r in &d.rows {
        assert_eq!(
            r.status,
            RowStatus::Walking(Regime::Periodic(1)),
            "phi = {}",
            r.value
        );
    }
    assert!(d.doublings.is_empty());
}

#[test]
fn the_markov_chain_is_built_from_the_walk_and_is_the_same_on_any_number_of_threads() {
    use ecc_sim::analysis::markov::{markov_mfpt, MarkovConfig};
    let s = goswami();
    let (_, cycle) = cycle_of(&s);
    let start = s.model.state_from_section(&cycle.points[0]);
    let cfg = MarkovConfig {
        sigma: 0.006,
        nodes: [6, 4, 3, 2],
        pilot: 800,
        ..MarkovConfig::default()
    };
    let r = on(2)
        .install(|| markov_mfpt(&s, &start, &cfg, &Control::none()))
        .unwrap();
    assert!(r.complete && r.states == 144 && r.transitions > r.states, "{r:?}");
    // A metastable walk: it falls, but not at once.
    assert!(r.lambda2 > 0.5 && r.lambda2 < 1.0, "{r:?}");
    assert!((r.mfpt - 1.0 / (1.0 - r.lambda2)).abs() < 1e-9 * r.mfpt);
    assert!(r.mfpt_start.is_finite() && r.mfpt_start >= 1.0, "{r:?}");
    assert!(r.outside >= 0.0 && r.outside <= r.outside_max && r.outside_max <= 1.0 + 1e-12);
    assert_eq!(
        r,
        on(1)
            .install(|| markov_mfpt(&s, &start, &cfg, &Control::none()))
            .unwrap()
    );
    // On smooth ground there is no chain to build: an error that says so, not a NaN.
    let e = markov_mfpt(&s, &start, &MarkovConfig { sigma: 0.0, ..cfg }, &Control::none()).unwrap_err();
    assert!(e.to_string().contains("sigma"), "{e}");
    // Settings whose walk would not end or whose buffers would not be bounded are refused by
    // name before anything walks.
    for (bad, name) in [
        (MarkovConfig { scan: 1001, ..cfg }, "scan"),
        (MarkovConfig { scan: 2, ..cfg }, "scan"),
        (MarkovConfig { z_tol: 1e-12, ..cfg }, "z_tol"),
        (
            MarkovConfig {
                z_tol: f64::NAN,
                ..cfg
            },
            "z_tol",
        ),
        (
            MarkovConfig {
                nodes: [64, 64, 64, 64],
                ..cfg
            },
            "nodes",
        ),
    ] {
        let e = bad.validate().unwrap_err();
        assert!(e.to_string().contains(name), "{name}: {e}");
    }
    // Stopped at once: marked incomplete, nothing made up.
    let stopped = markov_mfpt(
        &s,
        &start,
        &cfg,
        &Control {
            stop: &|| true,
            progress: &|_| {},
        },
    )
    .unwrap();
    assert!(!stopped.complete && stopped.mfpt.is_nan());
}

/// The cluster path's pieces: the plan carried as numbers and back bit for bit, the rows built
/// in any cut (here three uneven ranges, on different thread counts) are the rows of the whole,
/// and their estimate is `markov_mfpt`'s; bad plans, ranges and rows are refused by name.
#[test]
fn the_markov_chain_built_in_pieces_is_the_chain_built_at_once() {
    use ecc_sim::analysis::markov::{chain_rows, estimate, markov_mfpt, plan, MarkovConfig, MarkovPlan};
    let s = goswami();
    let (_, cycle) = cycle_of(&s);
    let start = s.model.state_from_section(&cycle.points[0]);
    let cfg = MarkovConfig {
        sigma: 0.006,
        nodes: [6, 4, 3, 2],
        pilot: 800,
        ..MarkovConfig::default()
    };
    let whole = on(2)
        .install(|| markov_mfpt(&s, &start, &cfg, &Control::none()))
        .unwrap();
    let p = plan(&s, &start, &cfg, &Control::none()).unwrap().unwrap();
    let numbers = p.to_numbers();
    let back = MarkovPlan::from_numbers(&numbers).unwrap();
    assert_eq!(back, p);
    assert_eq!(
        back.to_numbers().iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        numbers.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    let n = p.states() + 1;
    assert_eq!(n, 145);
    let mut rows = Vec::new();
    for (k, r) in [0..7, 7..100, 100..n].into_iter().enumerate() {
        let part = on(1 + k % 2)
            .install(|| chain_rows(&s, &start, &back, &cfg, r.clone(), &Control::none()))
            .unwrap()
            .unwrap();
        assert_eq!(part.len(), r.len());
        rows.extend(part);
    }
    let all = chain_rows(&s, &start, &p, &cfg, 0..n, &Control::none())
        .unwrap()
        .unwrap();
    assert_eq!(rows, all);
    assert_eq!(estimate(&back, rows.clone(), &Control::none()).unwrap(), whole);
    // Refused by name: numbers that are no plan, a range past the rows, rows that are not the
    // chain's.
    let mut bad = numbers.clone();
    bad[3] = 1.5;
    assert!(MarkovPlan::from_numbers(&bad)
        .unwrap_err()
        .to_string()
        .contains("plan"));
    assert!(MarkovPlan::from_numbers(&numbers[1..])
        .unwrap_err()
        .to_string()
        .contains("41"));
    let mut nan = numbers.clone();
    nan[9] = f64::NAN;
    assert!(MarkovPlan::from_numbers(&nan).is_err());
    let e = chain_rows(&s, &start, &p, &cfg, 100..n + 1, &Control::none()).unwrap_err();
    assert!(e.to_string().contains("rows"), "{e}");
    let e = estimate(&p, rows[1..].to_vec(), &Control::none()).unwrap_err();
    assert!(e.to_string().contains("145 rows"), "{e}");
    let mut wrong = rows.clone();
    wrong[3].entries.push((999, 0.1));
    assert!(estimate(&p, wrong, &Control::none())
        .unwrap_err()
        .to_string()
        .contains("columns"));
}

#[test]
fn the_markov_chain_and_monte_carlo_agree_on_the_mfpt_on_rough_slopes() {
    use ecc_sim::analysis::markov::{markov_mfpt, MarkovConfig};
    // The passive compass gait at sigma = 0.004 rad falls after some 70 steps: not in its first
    // steps from the cycle but after the slopes have walked its state to the fall edge, which is
    // what the chain must get right.
    let s = goswami();
    let (_, cycle) = cycle_of(&s);
    let start = s.model.state_from_section(&cycle.points[0]);
    let sigma = 0.004;
    let mc = on(2)
        .install(|| {
            terrain::mfpt(
                &s,
                &start,
                &TerrainConfig {
                    ground: Ground::Slope,
                    sigmas: vec![sigma],
                    rollouts: 1000,
                    cap: 2000,
                    seed: 5,
                    level: 0.95,
                },
                &Control::none(),
            )
        })
        .unwrap();
    let row = &mc.rows[0];
    assert_eq!(row.falls, 1000, "every rollout falls within the cap: {row:?}");
    // A mesh a little coarser than the default (6144 nodes), to keep the test short.
    let cfg = MarkovConfig {
        sigma,
        nodes: [16, 12, 8, 4],
        ..MarkovConfig::default()
    };
    let chain = on(2)
        .install(|| markov_mfpt(&s, &start, &cfg, &Control::none()))
        .unwrap();
    assert!(chain.complete && chain.outside < 1e-3, "{chain:?}");
    assert!(
        row.mfpt.lo <= chain.mfpt_start && chain.mfpt_start <= row.mfpt.hi,
        "chain {} (lambda2 {}) outside Monte Carlo's {} [{}, {}]",
        chain.mfpt_start,
        chain.lambda2,
        row.mfpt.mean,
        row.mfpt.lo,
        row.mfpt.hi
    );
    // From the cycle the first steps seldom fall: more steps than the metastable 1 / (1 - lambda2).
    assert!(
        chain.mfpt < chain.mfpt_start && chain.mfpt > 0.8 * chain.mfpt_start,
        "{chain:?}"
    );
}

#[test]
fn a_step_down_or_up_strikes_the_foothold_below_or_above_and_conserves_energy_on_the_way() {
    use ecc_sim::hybrid::Advance;
    use ecc_sim::walker::{WalkEvent, Walker};
    let s = goswami();
    let (_, cycle) = cycle_of(&s);
    let start = s.model.state_from_section(&cycle.points[0]);
    let phi = s.model.params().phi;
    let cfg = ecc_sim::hybrid::SimConfig {
        duration: 3.0,
        record_every: 0,
        ..*s.sim()
    };
    let mut strikes = Vec::new();
    for drop in [0.003, 0.0, -0.0005] {
        let m = s.model_on_ground(phi, drop).unwrap();
        let mut sim = m.start(&cfg, *s.controller(), 0.0, &start).unwrap();
        let ev = loop {
            match sim.advance() {
                Advance::Event(ev) if ev.is_heel_strike() => break ev,
                Advance::Ended(o) => panic!("drop {drop}: {o:?}"),
                _ => {}
            }
        };
        let pre = *ev.pre();
        // The swing foot is on the line of slope phi through (0, -drop), ahead of the stance
        // foot, and the passive swing kept its energy (RK4 at h = 1 ms: ~1e-9 J).
        let depth = m.swing_foot_clearance(&pre.theta) + drop * phi.cos();
        assert!(
            depth.abs() < 1e-9,
            "drop {drop}: foot {depth:e} m off the foothold"
        );
        assert!(
            pre.theta[0] > pre.theta[1],
            "drop {drop}: legs crossed at the strike"
        );
        let de = m.energy(&pre) - m.energy(&start);
        assert!(de.abs() < 1e-7, "drop {drop}: energy changed by {de:e} J");
        strikes.push(ev.t());
        // The state carries on: the step is walked from it as from any post-impact state.
        let r = poincare::step_from_state(&m, s.controller(), &cfg, &start, &mut || false).unwrap();
        assert_eq!(r.post, *ev.post());
    }
    // The descending foot reaches lower ground later, higher ground sooner.
    assert!(
        strikes[0] > strikes[1] && strikes[1] > strikes[2],
        "strike times {strikes:?}"
    );
    // Ground the walker cannot stand on is refused with its name.
    let e = s.model_on_ground(phi, 10.0).unwrap_err();
    assert!(e.to_string().contains("drop"), "{e}");
}

#[test]
fn the_kneed_biped_strikes_the_foothold_below_or_above_too() {
    use ecc_sim::hybrid::Advance;
    use ecc_sim::kneed::KneedScenario;
    use ecc_sim::walker::{WalkEvent, Walker};
    let s = KneedScenario::named("fig12").unwrap();
    let m0 = WalkerMap::new(s.clone()).unwrap();
    let cycle = bifurcation::attractor(&m0, &BifurcationConfig::default(), &mut || false).unwrap();
    let start = s.model.state_from_section(&cycle.points[0]);
    let phi = s.model.params().phi;
    let cfg = ecc_sim::hybrid::SimConfig {
        duration: 3.0,
        record_every: 0,
        ..*s.sim()
    };
    let mut strikes = Vec::new();
    for drop in [0.004, 0.0, -0.002] {
        let m = s.model_on_ground(phi, drop).unwrap();
        assert_eq!(m.ground_drop(), drop);
        let mut sim = m.start(&cfg, *s.controller(), 0.0, &start).unwrap();
        let ev = loop {
            match sim.advance() {
                Advance::Event(ev) if ev.is_heel_strike() => break ev,
                Advance::Ended(o) => panic!("drop {drop}: {o:?}"),
                _ => {}
            }
        };
        // The shank's tip (knee locked by then) is on the line through (0, -drop), ahead.
        let pre = ev.pre();
        let depth = m.swing_foot_clearance(&pre.theta) + drop * phi.cos();
        assert!(
            depth.abs() < 1e-9,
            "drop {drop}: foot {depth:e} m off the foothold"
        );
        assert!(m.swing_foot_ahead(&pre.theta) > 0.1, "drop {drop}: foot behind");
        strikes.push(ev.t());
    }
    assert!(
        strikes[0] > strikes[1] && strikes[1] > strikes[2],
        "strike times {strikes:?}"
    );
}

#[test]
fn mfpt_on_step_heights_is_unbounded_on_flat_ground_and_falls_with_their_spread() {
    let (cfg, t) = mfpt_falls_with_sigma(Ground::Height, [0.0, 0.003, 0.006], 3);
    // Not the slope Monte Carlo under another name: the same seed on slopes differs.
    let s = goswami();
    let (_, cycle) = cycle_of(&s);
    let start = s.model().state_from_section(&cycle.points[0]);
    let slopes = TerrainConfig {
        ground: Ground::Slope,
        ..cfg
    };
    assert_ne!(t, terrain::mfpt(&s, &start, &slopes, &Control::none()).unwrap());
}

/// A walker map that hides the batch path: every step on its own ([`StepMap`]'s default drive,
/// [`poincare::step_from_state`] underneath), the independent oracle of the lanes.
struct OneByOne(WalkerMap<Scenario>);

impl StepMap for OneByOne {
    fn start(&self, stop: &mut dyn FnMut() -> bool) -> Result<poincare::SectionPoint, bifurcation::StepFail> {
        self.0.start(stop)
    }
    fn step(
        &self,
        x: &poincare::SectionPoint,
        stop: &mut dyn FnMut() -> bool,
    ) -> Result<poincare::Return, bifurcation::StepFail> {
        self.0.step(x, stop)
    }
}

struct OneByOneFamily(WalkerFamily<Scenario>);

impl bifurcation::Family for OneByOneFamily {
    type Member = OneByOne;
    fn member(&self, p: f64) -> Result<OneByOne, String> {
        self.0.member(p).map(OneByOne)
    }
}

/// The batch path (steps of four walkers in SIMD lanes, a walk's next step as soon as its last
/// ends, the chunk heads beside the chunks) gives the one-by-one path's results bit for bit: a
/// bifurcation diagram across a doubling with falls at its end, a basin block with converging,
/// falling and undecided cells, and rough-ground rollouts against a loop of single steps.
#[test]
fn the_batch_path_is_the_one_by_one_path_bit_for_bit() {
    let s = goswami();
    let family = WalkerFamily::new(s.clone(), "phi").unwrap();
    let values = linspace("phi", 0.06, 0.16, 23).unwrap();
    let cfg = BifurcationConfig {
        transient: 30,
        window: 8,
        chunk: Chunking::Fixed(4),
        locate: false,
        ..BifurcationConfig::default()
    };
    for threads in [1, 2] {
        let batch =
            on(threads).install(|| bifurcation::rows(&family, &values, &cfg, &Control::none()).unwrap());
        let one = on(threads).install(|| {
            bifurcation::rows(&OneByOneFamily(family.clone()), &values, &cfg, &Control::none()).unwrap()
        });
        assert_eq!(batch, one, "{threads} threads");
        assert!(batch
            .iter()
            .any(|r| matches!(r.status, RowStatus::Walking(Regime::Periodic(2)))));
        assert!(batch.iter().any(|r| matches!(r.status, RowStatus::Fell { .. })));
    }

    let (m, cycle) = cycle_of(&s);
    let c = cycle.points[0];
    let bcfg = BasinConfig {
        axes: [0, 1],
        xs: linspace("x", c[0] - 0.3, c[0] + 0.3, 9).unwrap(),
        ys: linspace("y", c[1] - 0.6, c[1] + 0.6, 9).unwrap(),
        fixed: None,
        max_steps: 12,
        conv_tol: 1e-3,
    };
    let batch = basin::basin(&m, &cycle.points, &bcfg, &Control::none()).unwrap();
    let one = basin::basin(&OneByOne(m.clone()), &cycle.points, &bcfg, &Control::none()).unwrap();
    assert_eq!(batch, one);
    for kind in ["converged", "fell", "undecided"] {
        assert!(batch.cells.iter().any(|f| f.name() == kind), "no {kind} cell");
    }

    let start = s.model.state_from_section(&c);
    let spec = terrain::RolloutSpec {
        ground: Ground::Slope,
        phi0: s.param("phi").unwrap(),
        sigma: 0.006,
        cap: 40,
    };
    let mut rngs: Vec<_> = (0..7).map(|i| terrain::rollout_rng(3, 0, i)).collect();
    let batch = terrain::rollouts_of(&s, &start, &spec, &mut rngs, &mut || false);
    let cfg = bifurcation::WalkerMap::new(s.clone())
        .unwrap()
        .config()
        .to_owned();
    for (i, r) in batch.iter().enumerate() {
        // The same rollout as a loop of single steps.
        let mut rng = terrain::rollout_rng(3, 0, i as u32);
        let mut x = start;
        let mut expect = terrain::Rollout {
            steps: spec.cap,
            fell: false,
        };
        for n in 0..spec.cap {
            let z: f64 = rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut rng);
            match terrain::step_on(&s, spec.ground, spec.phi0, spec.sigma, z, &cfg, &x, &mut || false) {
                Ok(post) => x = post,
                Err(_) => {
                    expect = terrain::Rollout { steps: n, fell: true };
                    break;
                }
            }
        }
        assert_eq!(*r, Some(expect), "rollout {i}");
    }
    assert!(batch.iter().flatten().any(|r| r.fell) && batch.iter().flatten().any(|r| r.steps > 3));
}
