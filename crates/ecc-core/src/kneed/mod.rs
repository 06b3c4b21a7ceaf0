//! The kneed biped of §6 beyond its 3-link dynamics ([`crate::model::kneed`]): the locked-knee
//! mode, the impacts and the controllers.
//!
//! | piece | file | equations |
//! |---|---|---|
//! | 3-link model: `M`, `C`, `g`, energies, kinematics, `X_g` | [`crate::model::kneed`] | Eq. 39 |
//! | locked knee: the 2-link virtual compass | [`locked`] | Fig. 11, phases 4 and 8 |
//! | knee strike / active lock, its loss | [`impact`] | Eqs. 41–43 |
//! | heel strike with the knee locked straight | [`impact`] | Eqs. 4–6 with inertia |
//! | ECC with a torque ratio | [`control`] | Eq. 40 |
//!
//! ```
//! use ecc_core::kneed::{KneedController, KneedEcc, VirtualCompass};
//! use ecc_core::model::kneed::{KneedModel, KneedParams, KneedState};
//!
//! let model = KneedModel::new(KneedParams::table2()).unwrap();
//! // Just after a heel strike: knee straight and released.
//! let x = KneedState::straight([-0.25, 0.25], [1.0, 0.6]);
//! let ctrl = KneedEcc::fig12();
//! let out = ctrl.compute(&model, 0.0, &x);
//! assert!((model.power(&x, &out.u) - 5.0).abs() < 1e-12); // dE/dt = lambda (Eq. 40)
//! // The locked walker with a straight knee has the 3-link model's energy.
//! let vc = VirtualCompass::straight(&model);
//! let x2 = VirtualCompass::reduce(&x);
//! assert!((vc.energy(&x2) - model.energy(&x)).abs() < 1e-12);
//! ```

pub mod control;
pub mod impact;
pub mod locked;

pub use control::{KneedController, KneedEcc, KneedEccGains};
pub use impact::{
    heel_strike, heel_strike_impulse, knee_strike, knee_strike_energy_change, knee_strike_impulse,
    KneeStrike, KneedHeelStrike,
};
pub use locked::VirtualCompass;
