//! Learning laws: the `L` in `a_{k+1} = Q(a_k + L e_k)`, plus the current-cycle term.

use crate::Complex;
use crate::IlcError;
use crate::filter::Edge;

/// How the error derivative ė_k of PD- and PID-type laws is formed (docs/ilc.md choice 2). At
/// 1 kHz the divided and per-sample forms differ in gain by 1/Ts = 1000, so `kd` has
/// different units for each; they are named per variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schemars", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Derivative {
    /// The velocity error the caller passes to [`crate::Learner::record`] (e.g. reference
    /// velocity minus measured velocity, rad/s). `kd` in s. Frequency response taken as the
    /// ideal j·2πf.
    MeasuredVelocityError,
    /// `(e[i] − e[i−1]) / Ts`, as Simulink's Derivative block at a fixed step — the most
    /// likely reading of thesis eq 4.3. `kd` in s. Response (1 − z⁻¹)/Ts. **Default.**
    #[default]
    BackwardDifference,
    /// `(e[i+1] − e[i−1]) / (2Ts)`: non-causal (allowed between cycles), zero phase. `kd` in s.
    /// Response j·sin(ωTs)/Ts.
    CentralDifference,
    /// `e[i] − e[i−1]` without division. `kd` dimensionless. Response 1 − z⁻¹.
    PerSampleDifference,
}

/// Parameters of the learning law. With `e_k` the error recorded in cycle k and `m =
/// lead_samples`, the learned increment at sample i is
///
/// `Δ[i] = kp·e_k[i+m] + kd·ė_k[i+m] + ki·∫₀^{(i+m)Ts} e_k dt`
///
/// (P-type thesis eq 4.1 with kd = ki = 0; PD-type eq 4.3 with ki = 0; PID-type eq 1.2,
/// Arimoto 1985, Φ = kp, Γ = kd, Ψ = ki), and the correction applied at sample i of cycle
/// k+1 is `u_{k+1}[i] + kc·e_{k+1}[latest]` (the current-cycle "CITE" term, using the most
/// recently recorded error of the running cycle). Indices past the cycle's ends follow
/// [`crate::Edge`].
///
/// All gains default to 0 (no learning); use the constructors.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct LawConfig {
    /// Proportional learning gain, dimensionless (Φ of eq 1.2, kp of eq 4.1). Default 0.
    pub kp: f64,
    /// Derivative learning gain (Γ of eq 1.2, kd of eq 4.3); s, or dimensionless for
    /// [`Derivative::PerSampleDifference`]. Default 0.
    pub kd: f64,
    /// Integral learning gain (Ψ of eq 1.2), 1/s. The integral runs from the start of the
    /// cycle (trapezoid rule) and restarts each cycle. Default 0.
    pub ki: f64,
    /// How ė is formed. Default [`Derivative::BackwardDifference`].
    pub derivative: Derivative,
    /// Phase lead m: learn from e_k(t + m·Ts), samples. Default 0.
    pub lead_samples: u32,
    /// Current-cycle (CITE) gain kc, dimensionless: adds kc × the latest recorded error of the
    /// running cycle to the correction. It is feedback, not learned; it is not stored in the
    /// correction and not differentiated for [`crate::Injection::SerialFull`]. Default 0.
    pub kc: f64,
}

impl Default for LawConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl LawConfig {
    /// No learning: all gains 0, backward difference, no lead.
    pub const DEFAULT: Self = Self {
        kp: 0.0,
        kd: 0.0,
        ki: 0.0,
        derivative: Derivative::BackwardDifference,
        lead_samples: 0,
        kc: 0.0,
    };

    /// P-type, thesis eq 4.1: `u_{k+1} = u_k + kp·e_k`.
    pub const fn p_type(kp: f64) -> Self {
        Self {
            kp,
            ..Self::DEFAULT
        }
    }

    /// PD-type, thesis eq 4.3: `u_{k+1} = u_k + kp·e_k + kd·ė_k` with ė from `derivative`.
    pub const fn pd_type(kp: f64, kd: f64, derivative: Derivative) -> Self {
        Self {
            kp,
            kd,
            derivative,
            ..Self::DEFAULT
        }
    }

    /// PID-type, thesis eq 1.2: `u_{k+1} = u_k + Φe_k + Γė_k + Ψ∫e_k dt` with Φ = kp,
    /// Γ = kd, Ψ = ki.
    pub const fn pid_type(kp: f64, ki: f64, kd: f64, derivative: Derivative) -> Self {
        Self {
            kp,
            kd,
            ki,
            derivative,
            ..Self::DEFAULT
        }
    }

    /// The same law learning from e_k(t + m·Ts).
    pub const fn with_lead(self, lead_samples: u32) -> Self {
        Self {
            lead_samples,
            ..self
        }
    }

    /// The same law plus a current-cycle term kc·e_{k+1}.
    pub const fn with_current(self, kc: f64) -> Self {
        Self { kc, ..self }
    }

    /// Checks every gain is finite.
    pub fn validate(&self) -> Result<(), IlcError> {
        for (name, value) in [
            ("kp", self.kp),
            ("kd", self.kd),
            ("ki", self.ki),
            ("kc", self.kc),
        ] {
            if !value.is_finite() {
                return Err(IlcError::InvalidParameter { name, value });
            }
        }
        Ok(())
    }

    /// `u += L(e, ė)`: adds the learned increment `Δ[i]` (see [`LawConfig`]) of the errors
    /// `e` and their rates `e_rate` (read only by [`Derivative::MeasuredVelocityError`]) of
    /// one cycle sampled at `ts_s` to `u`, with indices past the ends per `edge`. `scratch`
    /// holds the increment before the lead shift (unused by a P-type law, which adds `kp·e`
    /// straight from `e`). The [`crate::Learner`] and any lifted (whole-cycle) model of the
    /// law run this.
    ///
    /// # Errors
    /// [`IlcError::LengthMismatch`] when `e`, `e_rate` or `scratch` is shorter than `u`.
    pub fn add_increment(
        &self,
        ts_s: f64,
        edge: Edge,
        e: &[f64],
        e_rate: &[f64],
        scratch: &mut [f64],
        u: &mut [f64],
    ) -> Result<(), IlcError> {
        let n = u.len();
        let short = |got: usize| IlcError::LengthMismatch { expected: n, got };
        let e = e.get(..n).ok_or(short(e.len()))?;
        let lead = self.lead_samples as usize;
        if self.kd == 0.0 && self.ki == 0.0 {
            add_shifted(u, self.kp, e, lead, edge);
            return Ok(());
        }
        let e_rate = e_rate.get(..n).ok_or(short(e_rate.len()))?;
        let got = scratch.len();
        let inc = scratch.get_mut(..n).ok_or(short(got))?;
        self.increment(ts_s, edge, e, e_rate, inc);
        add_shifted(u, 1.0, inc, lead, edge);
        Ok(())
    }

    /// The learned increment before the lead shift (eqs 4.1, 4.3, 1.2):
    /// `inc[j] = kp·e[j] + kd·ė[j] + ki·∫₀^{jTs} e dt`, with e[−1] and e[n] from `edge`.
    /// The slices have the same length.
    fn increment(&self, ts: f64, edge: Edge, e: &[f64], e_rate: &[f64], inc: &mut [f64]) {
        let (Some(&first), Some(&last)) = (e.first(), e.last()) else {
            return;
        };
        let (before_first, after_last) = edge.outside(first, last);
        let mut prev = before_first;
        let mut integral = 0.0;
        for (j, (out, (&ej, &e_rate_j))) in inc.iter_mut().zip(e.iter().zip(e_rate)).enumerate() {
            let next = e.get(j + 1).copied().unwrap_or(after_last);
            let d = match self.derivative {
                Derivative::MeasuredVelocityError => e_rate_j,
                Derivative::BackwardDifference => (ej - prev) / ts,
                Derivative::CentralDifference => (next - prev) / (2.0 * ts),
                Derivative::PerSampleDifference => ej - prev,
            };
            // Trapezoid rule from the cycle start (the integral restarts every cycle).
            if j > 0 {
                integral += 0.5 * ts * (ej + prev);
            }
            *out = self.kp * ej + self.kd * d + self.ki * integral;
            prev = ej;
        }
    }

    /// Frequency response L(e^{jω}) of the learned part at `freq_hz` for sample period `ts_s`,
    /// ω = 2π·f·Ts, z = e^{jω}:
    ///
    /// `L(z) = z^m · (kp + kd·D(z) + ki·I(z))`
    ///
    /// with D from [`Derivative`] and `I(z) = (Ts/2)(1 + z⁻¹)/(1 − z⁻¹)` (trapezoid running
    /// sum; infinite at f = 0 when ki ≠ 0, and only an approximation of the integral that
    /// restarts every cycle). `kc` is not part of L: see [`crate::analysis::with_current_term`].
    pub fn frequency_response(&self, freq_hz: f64, ts_s: f64) -> Complex {
        let w = 2.0 * core::f64::consts::PI * freq_hz * ts_s;
        let z_inv = Complex::cis(-w);
        let one_minus = Complex::ONE - z_inv;
        let d = match self.derivative {
            Derivative::MeasuredVelocityError => {
                Complex::new(0.0, 2.0 * core::f64::consts::PI * freq_hz)
            }
            Derivative::BackwardDifference => one_minus * (1.0 / ts_s),
            Derivative::CentralDifference => Complex::new(0.0, libm::sin(w) / ts_s),
            Derivative::PerSampleDifference => one_minus,
        };
        let mut base = Complex::from(self.kp) + d * self.kd;
        if self.ki != 0.0 {
            let i = (Complex::ONE + z_inv) * (0.5 * ts_s) / one_minus;
            base += i * self.ki;
        }
        Complex::cis(w * f64::from(self.lead_samples)) * base
    }
}

/// `u[i] += k·src[i + m]` for every i (indices past the end per `edge`), on the two
/// contiguous runs the shift makes.
fn add_shifted(u: &mut [f64], k: f64, src: &[f64], m: usize, edge: Edge) {
    let n = u.len();
    if n == 0 || src.len() != n {
        return;
    }
    // u[..n − s] reads src[s..]; u[n − s..] reads src[..s] (periodic) or the last sample
    // (hold).
    let s = match edge {
        Edge::Periodic => m % n,
        Edge::Hold => m.min(n),
    };
    let (u_head, u_tail) = u.split_at_mut(n - s);
    let (src_wrap, src_head) = src.split_at(s);
    for (ui, &xi) in u_head.iter_mut().zip(src_head) {
        *ui += k * xi;
    }
    match edge {
        Edge::Periodic => {
            for (ui, &xi) in u_tail.iter_mut().zip(src_wrap) {
                *ui += k * xi;
            }
        }
        Edge::Hold => {
            if let Some(&held) = src.last() {
                for ui in u_tail.iter_mut() {
                    *ui += k * held;
                }
            }
        }
    }
}
