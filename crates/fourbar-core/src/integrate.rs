//! Fixed-step explicit Runge–Kutta integrators over `[f64; N]` states, with a fallible
//! derivative so that a model error (unreachable state) stops the step instead of producing
//! NaN.
//!
//! - [`Integrator::Rk4`]: the classical fourth-order method.
//! - [`Integrator::Rk8`]: the eighth-order, 12-stage solution of Dormand and Prince's DOP853
//!   (E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential Equations I*, 2nd ed.,
//!   Springer 1993, section II.10; coefficients as in Hairer's `dop853.f`), used here without
//!   its error estimators. The thesis simulated with Simulink's fixed-step `ode8`, the
//!   Dormand–Prince RK8(7)13M: another eighth-order method, so results agree to the order of
//!   the truncation error, not bit for bit.

/// A fixed-step explicit Runge–Kutta method.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum Integrator {
    /// Classical Runge–Kutta, order 4, 4 derivative evaluations per step.
    Rk4,
    /// DOP853's eighth-order solution, 12 derivative evaluations per step.
    #[default]
    Rk8,
}

/// DOP853 nodes c_i (Hairer's `dop853.f`; c1 = 0, c12 = 1).
// Digits as published, so the table can be checked against the source.
#[allow(clippy::excessive_precision)]
const C8: [f64; 12] = [
    0.0,
    0.526001519587677318785587544488e-01,
    0.789002279381515978178381316732e-01,
    0.118350341907227396726757197510e+00,
    0.281649658092772603273242802490e+00,
    0.333333333333333333333333333333e+00,
    0.25e+00,
    0.307692307692307692307692307692e+00,
    0.651282051282051282051282051282e+00,
    0.6e+00,
    0.857142857142857142857142857142e+00,
    1.0,
];

/// DOP853 coupling coefficients a_ij, row i = stage i (lower triangular, Hairer's `dop853.f`).
// Digits as published, so the table can be checked against the source.
#[allow(clippy::excessive_precision)]
const A8: [[f64; 12]; 12] = [
    [0.0; 12],
    [
        5.26001519587677318785587544488e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        1.97250569845378994544595329183e-2,
        5.91751709536136983633785987549e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        2.95875854768068491816892993775e-2,
        0.0,
        8.87627564304205475450678981324e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        2.41365134159266685502369798665e-1,
        0.0,
        -8.84549479328286085344864962717e-1,
        9.24834003261792003115737966543e-1,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        3.7037037037037037037037037037e-2,
        0.0,
        0.0,
        1.70828608729473871279604482173e-1,
        1.25467687566822425016691814123e-1,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        3.7109375e-2,
        0.0,
        0.0,
        1.70252211019544039314978060272e-1,
        6.02165389804559606850219397283e-2,
        -1.7578125e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        3.70920001185047927108779319836e-2,
        0.0,
        0.0,
        1.70383925712239993810214054705e-1,
        1.07262030446373284651809199168e-1,
        -1.53194377486244017527936158236e-2,
        8.27378916381402288758473766002e-3,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        6.24110958716075717114429577812e-1,
        0.0,
        0.0,
        -3.36089262944694129406857109825e0,
        -8.68219346841726006818189891453e-1,
        2.75920996994467083049415600797e1,
        2.01540675504778934086186788979e1,
        -4.34898841810699588477366255144e1,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        4.77662536438264365890433908527e-1,
        0.0,
        0.0,
        -2.48811461997166764192642586468e0,
        -5.90290826836842996371446475743e-1,
        2.12300514481811942347288949897e1,
        1.52792336328824235832596922938e1,
        -3.32882109689848629194453265587e1,
        -2.03312017085086261358222928593e-2,
        0.0,
        0.0,
        0.0,
    ],
    [
        -9.3714243008598732571704021658e-1,
        0.0,
        0.0,
        5.18637242884406370830023853209e0,
        1.09143734899672957818500254654e0,
        -8.14978701074692612513997267357e0,
        -1.85200656599969598641566180701e1,
        2.27394870993505042818970056734e1,
        2.49360555267965238987089396762e0,
        -3.0467644718982195003823669022e0,
        0.0,
        0.0,
    ],
    [
        2.27331014751653820792359768449e0,
        0.0,
        0.0,
        -1.05344954667372501984066689879e1,
        -2.00087205822486249909675718444e0,
        -1.79589318631187989172765950534e1,
        2.79488845294199600508499808837e1,
        -2.85899827713502369474065508674e0,
        -8.87285693353062954433549289258e0,
        1.23605671757943030647266201528e1,
        6.43392746015763530355970484046e-1,
        0.0,
    ],
];

/// DOP853 eighth-order weights b_i (b2..b5 = 0; Hairer's `dop853.f`).
// Digits as published, so the table can be checked against the source.
#[allow(clippy::excessive_precision)]
const B8: [f64; 12] = [
    5.42937341165687622380535766363e-2,
    0.0,
    0.0,
    0.0,
    0.0,
    4.45031289275240888144113950566e0,
    1.89151789931450038304281599044e0,
    -5.8012039600105847814672114227e0,
    3.1116436695781989440891606237e-1,
    -1.52160949662516078556178806805e-1,
    2.01365400804030348374776537501e-1,
    4.47106157277725905176885569043e-2,
];

/// x + h·Σ w_j k_j over the first `n` stages.
#[inline]
fn combine<const N: usize>(x: &[f64; N], h: f64, w: &[f64], k: &[[f64; N]]) -> [f64; N] {
    let mut out = *x;
    for (wj, kj) in w.iter().zip(k) {
        if *wj != 0.0 {
            let hw = h * wj;
            for (o, kv) in out.iter_mut().zip(kj) {
                *o += hw * kv;
            }
        }
    }
    out
}

impl Integrator {
    /// Number of derivative evaluations per step.
    #[must_use]
    pub const fn stages(self) -> usize {
        match self {
            Self::Rk4 => 4,
            Self::Rk8 => 12,
        }
    }

    /// Order of accuracy (global error ∝ hᵖ).
    #[must_use]
    pub const fn order(self) -> u32 {
        match self {
            Self::Rk4 => 4,
            Self::Rk8 => 8,
        }
    }

    /// One step of size `h` of ẋ = f(t, x) from (t, x). Any error of `f` is returned at once.
    ///
    /// # Errors
    /// The first error returned by `f`.
    pub fn step<const N: usize, E>(
        self,
        mut f: impl FnMut(f64, &[f64; N]) -> Result<[f64; N], E>,
        t: f64,
        x: &[f64; N],
        h: f64,
    ) -> Result<[f64; N], E> {
        match self {
            Self::Rk4 => {
                let k1 = f(t, x)?;
                let k2 = f(t + 0.5 * h, &combine(x, 0.5 * h, &[1.0], &[k1]))?;
                let k3 = f(t + 0.5 * h, &combine(x, 0.5 * h, &[1.0], &[k2]))?;
                let k4 = f(t + h, &combine(x, h, &[1.0], &[k3]))?;
                Ok(combine(
                    x,
                    h,
                    &[1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0],
                    &[k1, k2, k3, k4],
                ))
            }
            Self::Rk8 => {
                let mut k = [[0.0; N]; 12];
                for (i, (a_row, &c)) in A8.iter().zip(&C8).enumerate() {
                    // Stage i from the stages before it (row i of A is zero from i on).
                    let (done, rest) = k.split_at_mut(i);
                    let xi = combine(x, h, a_row, done);
                    if let Some(ki) = rest.first_mut() {
                        *ki = f(t + c * h, &xi)?;
                    }
                }
                Ok(combine(x, h, &B8, &k))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Row sums of A equal the nodes (the consistency condition of explicit RK).
    #[test]
    fn dop853_rows_sum_to_nodes() {
        for i in 0..12 {
            let s: f64 = A8[i].iter().sum();
            assert!((s - C8[i]).abs() < 1e-14, "row {i}: {s} vs {}", C8[i]);
        }
    }

    /// Order conditions up to 3 (Σb = 1, Σb c = 1/2, Σb c² = 1/3, Σ b a c = 1/6), a check on
    /// the transcription of the weights.
    #[test]
    fn dop853_low_order_conditions() {
        let sb: f64 = B8.iter().sum();
        let sbc: f64 = B8.iter().zip(&C8).map(|(b, c)| b * c).sum();
        let sbc2: f64 = B8.iter().zip(&C8).map(|(b, c)| b * c * c).sum();
        let mut sbac = 0.0;
        for i in 0..12 {
            let ac: f64 = A8[i].iter().zip(&C8).map(|(a, c)| a * c).sum();
            sbac += B8[i] * ac;
        }
        assert!((sb - 1.0).abs() < 1e-14);
        assert!((sbc - 0.5).abs() < 1e-14);
        assert!((sbc2 - 1.0 / 3.0).abs() < 1e-14);
        assert!((sbac - 1.0 / 6.0).abs() < 1e-14);
    }
}
