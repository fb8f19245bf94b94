//! The drive behind the ESC: the CiA 402 power state machine (using [`ethercat_drive::cia402`]),
//! cyclic synchronous torque (mode 10), quick stop, fault reaction and fault reset, and the
//! simulated four-bar driven through motor torque, pulley and encoder.

use crate::od::{Od, idx};
use core::f64::consts::TAU;
use ethercat_drive::cia402::{
    Controlword, ModeOfOperation, PowerState, Statusword, drive_transition,
};
use fourbar_core::{Model, ModelError, Plant};

/// Error code 0x603F set when the SM watchdog fires in OP (CiA 301: life guard / heartbeat).
pub const ERROR_CODE_COMMUNICATION: u16 = 0x8130;
/// Error code 0x603F set when the simulated plant fails (unreachable pose, non-finite state):
/// manufacturer specific.
pub const ERROR_CODE_SIMULATION: u16 = 0xFF01;

/// What the drive simulates: anything that integrates a link torque and reports the link
/// angle and velocity. [`fourbar_core::Plant`] implements it for every [`Model`], so a model
/// built from a mechanism description works as well as the hand-derived four-bar.
pub trait PlantModel: Send {
    /// Integrates the plant over `dt_s` with `tau_link_nm` held.
    ///
    /// # Errors
    /// The model's error when the state leaves its domain.
    fn step(&mut self, tau_link_nm: f64, dt_s: f64) -> Result<(), ModelError>;
    /// Link-1 angle in rad.
    fn theta1_rad(&self) -> f64;
    /// Link-1 angular velocity in rad/s.
    fn theta1d_rad_s(&self) -> f64;
    /// Motor turns per link turn (4 for the thesis's 1:4 pulley).
    fn transmission_ratio(&self) -> f64;
}

impl<M: Model + Send> PlantModel for Plant<M> {
    fn step(&mut self, tau_link_nm: f64, dt_s: f64) -> Result<(), ModelError> {
        Plant::step(self, tau_link_nm, dt_s)
    }
    fn theta1_rad(&self) -> f64 {
        self.theta1_rad
    }
    fn theta1d_rad_s(&self) -> f64 {
        self.theta1d_rad_s
    }
    fn transmission_ratio(&self) -> f64 {
        self.model.transmission_ratio()
    }
}

/// What "per mille" in 0x6071/0x6072/0x6077 refers to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TorqueBasis {
    /// Per mille of the motor rated torque 0x6076 (CiA 402).
    RatedTorque,
    /// Per mille of the motor rated current 0x6075, turned into torque with the motor's
    /// torque constant (what Elmo drives do in practice).
    RatedCurrent {
        /// Torque constant in N·m/A.
        torque_constant_nm_per_a: f64,
    },
}

/// How the simulated plant advances in time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantClock {
    /// One step of `dt_s` per process-data cycle received (each complete SM2 write): the
    /// plant runs in lock-step with the master, deterministic, as fast as the master sends.
    Lockstep {
        /// Step per cycle in s.
        dt_s: f64,
    },
    /// Steps of the elapsed wall-clock time (split into steps of at most `max_step_s`),
    /// whether or not frames arrive: a drive that runs on its own clock.
    RealTime {
        /// Largest integration step in s.
        max_step_s: f64,
    },
}

/// The feedback the drive reports, in its own units.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriveFeedback {
    /// Statusword 0x6041.
    pub statusword: u16,
    /// Position actual 0x6064, counts.
    pub position_counts: i32,
    /// Velocity actual 0x606C, counts/s.
    pub velocity_counts_per_s: i32,
    /// Torque actual 0x6077, per mille.
    pub torque_per_mille: i16,
    /// Error code 0x603F.
    pub error_code: u16,
    /// Modes of operation display 0x6061.
    pub mode_display: i8,
}

/// Settings of the drive logic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DriveParams {
    pub counts_per_motor_turn: f64,
    pub zero_offset_counts: i64,
    pub torque_basis: TorqueBasis,
}

/// The CiA 402 drive with its plant.
pub(crate) struct Drive {
    pub plant: Box<dyn PlantModel>,
    params: DriveParams,
    pub state: PowerState,
    prev_controlword: Controlword,
    pending_fault: Option<u16>,
    /// Sign of the motor velocity when the quick stop started (braking until it changes).
    quick_stop_sign: f64,
    /// Link torque applied during the last step, N·m.
    pub tau_link_nm: f64,
    /// Whether the last command was clipped by 0x6072.
    limited: bool,
}

impl Drive {
    pub fn new(plant: Box<dyn PlantModel>, params: DriveParams) -> Self {
        Self {
            plant,
            params,
            // The drive leaves "not ready to switch on" by itself after its self test.
            state: PowerState::SwitchOnDisabled,
            prev_controlword: Controlword(0),
            pending_fault: None,
            quick_stop_sign: 0.0,
            tau_link_nm: 0.0,
            limited: false,
        }
    }

    /// Requests a fault: fault reaction active on the next cycle, then fault.
    pub fn inject_fault(&mut self, error_code: u16) {
        self.pending_fault = Some(error_code);
    }

    /// Turns the power stage off at once (communication loss): fault with `error_code`.
    pub fn fault_now(&mut self, od: &mut Od, error_code: u16) {
        self.state = PowerState::Fault;
        od.set(idx::ERROR_CODE, &error_code.to_le_bytes());
        self.tau_link_nm = 0.0;
        self.publish(od, 0);
    }

    /// Leaves torque on only where the drive may keep it after OP was left on request.
    pub fn disable(&mut self, od: &mut Od) {
        if !self.state.is_fault() {
            self.state = PowerState::SwitchOnDisabled;
        }
        self.tau_link_nm = 0.0;
        self.publish(od, 0);
    }

    /// Per mille → motor N·m.
    fn per_mille_to_motor_nm(&self, od: &Od, per_mille: f64) -> f64 {
        match self.params.torque_basis {
            TorqueBasis::RatedTorque => {
                per_mille / 1000.0 * f64::from(od.get_u32(idx::RATED_TORQUE)) / 1000.0
            }
            TorqueBasis::RatedCurrent {
                torque_constant_nm_per_a,
            } => {
                per_mille / 1000.0 * f64::from(od.get_u32(idx::RATED_CURRENT)) / 1000.0
                    * torque_constant_nm_per_a
            }
        }
    }

    /// One drive cycle: read the commands from the dictionary, run the state machine, apply
    /// torque to the plant for `dt_s`, write the feedback back. `outputs_valid` is false
    /// outside OP, where the fieldbus commands are ignored (outputs in safe state).
    pub fn cycle(&mut self, od: &mut Od, dt_s: f64, outputs_valid: bool) {
        let cw = if outputs_valid {
            Controlword(od.get_u16(idx::CONTROLWORD))
        } else {
            self.prev_controlword
        };
        let cmd = cw.command(self.prev_controlword);
        self.prev_controlword = cw;
        if let Some(code) = self.pending_fault.take() {
            od.set(idx::ERROR_CODE, &code.to_le_bytes());
            self.state = PowerState::FaultReactionActive; // transition 13
        } else if self.state == PowerState::FaultReactionActive {
            self.state = PowerState::Fault; // transition 14: the power stage is off
        } else {
            let before = self.state;
            self.state = drive_transition(self.state, cmd);
            if before == PowerState::Fault && self.state != PowerState::Fault {
                od.set(idx::ERROR_CODE, &0u16.to_le_bytes());
            }
            if before != PowerState::QuickStopActive && self.state == PowerState::QuickStopActive {
                self.quick_stop_sign = self.plant.theta1d_rad_s().signum();
            }
        }

        // Mode display follows the command for modes this drive can run (only CST).
        let mode = ModeOfOperation::from_raw(od.get_i8(idx::MODES));
        if matches!(
            mode,
            ModeOfOperation::CyclicSyncTorque | ModeOfOperation::NoMode
        ) {
            od.set(idx::MODES_DISPLAY, &[mode.raw() as u8]);
        }
        let display = ModeOfOperation::from_raw(od.get_i8(idx::MODES_DISPLAY));

        let max = f64::from(od.get_u16(idx::MAX_TORQUE));
        let ratio = self.plant.transmission_ratio();
        self.limited = false;
        let per_mille = match self.state {
            PowerState::OperationEnabled if display == ModeOfOperation::CyclicSyncTorque => {
                let target = f64::from(od.get_i16(idx::TARGET_TORQUE));
                let t = target.clamp(-max, max);
                self.limited = t != target;
                t
            }
            PowerState::QuickStopActive => self.quick_stop_torque(od, max),
            _ => 0.0,
        };
        // τ_motor from per mille; τ_link = ratio · τ_motor (thesis eq 2.24: motor = link / 4).
        let tau_motor = self.per_mille_to_motor_nm(od, per_mille);
        self.tau_link_nm = tau_motor * ratio;
        if dt_s > 0.0 && self.plant.step(self.tau_link_nm, dt_s).is_err() {
            self.inject_fault(ERROR_CODE_SIMULATION);
            self.tau_link_nm = 0.0;
        }
        self.publish(od, per_mille.round() as i16);
    }

    /// Quick stop in CST: brake with the torque limit against the motion until the velocity
    /// changes sign, then (option codes 1, 2) switch on disabled or (5, 6) stay in quick stop
    /// active; option code 0 disables the power stage at once (0x605A, CiA 402 §10.3.5).
    fn quick_stop_torque(&mut self, od: &Od, max: f64) -> f64 {
        let option = od.get_i16(idx::QUICK_STOP_OPTION);
        let v = self.plant.theta1d_rad_s();
        let stopped = v == 0.0 || v.signum() != self.quick_stop_sign;
        if option == 0 || stopped {
            if !matches!(option, 5..=8) {
                self.state = PowerState::SwitchOnDisabled;
            }
            return 0.0;
        }
        -self.quick_stop_sign * max
    }

    /// The feedback values in drive units.
    pub fn feedback(&self, torque_per_mille: i16, od: &Od) -> DriveFeedback {
        let turns = self.plant.theta1_rad() * self.plant.transmission_ratio() / TAU;
        let counts = self.params.zero_offset_counts
            + (turns * self.params.counts_per_motor_turn).round() as i64;
        let vel = self.plant.theta1d_rad_s() * self.plant.transmission_ratio() / TAU
            * self.params.counts_per_motor_turn;
        let mut sw = Statusword::from_state(self.state).bits() | Statusword::REMOTE;
        if self.limited {
            sw |= Statusword::INTERNAL_LIMIT;
        }
        DriveFeedback {
            statusword: sw,
            // Position actual wraps like a 32-bit counter.
            position_counts: counts as i32,
            velocity_counts_per_s: vel.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX))
                as i32,
            torque_per_mille,
            error_code: od.get_u16(idx::ERROR_CODE),
            mode_display: od.get_i8(idx::MODES_DISPLAY),
        }
    }

    fn publish(&self, od: &mut Od, torque_per_mille: i16) {
        let f = self.feedback(torque_per_mille, od);
        od.set(idx::STATUSWORD, &f.statusword.to_le_bytes());
        od.set(idx::POSITION_ACTUAL, &f.position_counts.to_le_bytes());
        od.set(idx::VELOCITY_ACTUAL, &f.velocity_counts_per_s.to_le_bytes());
        od.set(idx::TORQUE_ACTUAL, &f.torque_per_mille.to_le_bytes());
    }

    /// Writes the current feedback into the dictionary without stepping (power-on).
    pub fn publish_initial(&self, od: &mut Od) {
        self.publish(od, 0);
    }
}
