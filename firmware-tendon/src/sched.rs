//! The cyclic executive: the seven processes of the paper's hand controller as a
//! statically scheduled task set in 1 ms minor frames.
//!
//! Every frame runs, in this order, the tasks due in it (period in frames, offset):
//! scheduler bookkeeping, plan reader/interpolator, the three finger kinematics
//! tasks, the hand control law, then robot/hand information exchange. Each run is
//! timed with the [`Clock`]; a run longer than its budget counts as an overrun. The
//! control law runs in every frame in which the executive gets the processor; frames
//! the executive never saw (the main loop came late) are counted as missed, and a run
//! of [`Executive::missed_frames_fault`] consecutive misses (default
//! [`Executive::MISSED_FRAMES_FAULT`]) is an overrun ([`Executive::loop_overrun`]);
//! the application latches `LOOP_OVERRUN` for it while the motors are under control.

use crate::hw::Clock;

/// Number of tasks.
pub const TASKS: usize = 7;

/// The seven processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum TaskId {
    /// The scheduler itself (frame bookkeeping, dispatch decisions).
    Scheduler = 0,
    /// Reader of the off-line planned path, interpolator.
    PlanReader = 1,
    /// Kinematics of finger 0.
    Kinematics0 = 2,
    /// Kinematics of finger 1.
    Kinematics1 = 3,
    /// Kinematics of finger 2.
    Kinematics2 = 4,
    /// Hand control law (estimation, tension distribution, 12 motor loops).
    ControlLaw = 5,
    /// Robot/hand information exchange (setpoints in, telemetry and status out).
    InfoExchange = 6,
}

impl TaskId {
    /// All tasks in dispatch order.
    pub const ALL: [TaskId; TASKS] = [
        TaskId::Scheduler,
        TaskId::PlanReader,
        TaskId::Kinematics0,
        TaskId::Kinematics1,
        TaskId::Kinematics2,
        TaskId::ControlLaw,
        TaskId::InfoExchange,
    ];

    /// Kinematics task of finger `f`.
    pub const fn kinematics(f: usize) -> TaskId {
        match f {
            0 => TaskId::Kinematics0,
            1 => TaskId::Kinematics1,
            _ => TaskId::Kinematics2,
        }
    }

    /// Index (= telemetry task number).
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// Static schedule entry of one task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TaskSpec {
    /// Period in minor frames (>= 1).
    pub period_frames: u32,
    /// Frame offset within the period.
    pub offset_frames: u32,
    /// Execution budget, ns.
    pub budget_ns: u32,
}

/// Measured timing of one task.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TaskStats {
    /// Runs.
    pub runs: u64,
    /// Last execution time, ns.
    pub last_exec_ns: u64,
    /// Worst execution time, ns.
    pub max_exec_ns: u64,
    /// Sum of execution times, ns.
    pub total_exec_ns: u64,
    /// Runs over budget.
    pub overruns: u32,
}

/// The executive: schedule, frame clock, measurements.
#[derive(Clone, Debug)]
pub struct Executive {
    specs: [TaskSpec; TASKS],
    stats: [TaskStats; TASKS],
    frame_us: u64,
    next_frame_us: Option<u64>,
    frame: u64,
    missed_frames: u64,
    consecutive_missed: u32,
    missed_frames_fault: u32,
    injected_ns: [u64; TASKS],
    last_control_us: Option<u64>,
    max_control_gap_us: u64,
}

impl Executive {
    /// Minor frame length, us (1 kHz control rate).
    pub const FRAME_US: u64 = 1000;
    /// Default number of consecutive missed frames that raise `LOOP_OVERRUN`.
    pub const MISSED_FRAMES_FAULT: u32 = 3;

    /// The default task table (see the README): everything at 1 kHz except the
    /// information exchange every `info_period_frames`.
    pub fn new(info_period_frames: u32) -> Self {
        let s = |p: u32, o: u32, b_us: u32| TaskSpec {
            period_frames: p,
            offset_frames: o,
            budget_ns: b_us * 1000,
        };
        Executive {
            specs: [
                s(1, 0, 20),
                s(1, 0, 50),
                s(1, 0, 40),
                s(1, 0, 40),
                s(1, 0, 40),
                s(1, 0, 150),
                s(info_period_frames.max(1), 0, 100),
            ],
            stats: [TaskStats::default(); TASKS],
            frame_us: Self::FRAME_US,
            next_frame_us: None,
            frame: 0,
            missed_frames: 0,
            consecutive_missed: 0,
            missed_frames_fault: Self::MISSED_FRAMES_FAULT,
            injected_ns: [0; TASKS],
            last_control_us: None,
            max_control_gap_us: 0,
        }
    }

    /// The schedule entry of `task`.
    pub fn spec(&self, task: TaskId) -> TaskSpec {
        self.specs[task.index()]
    }

    /// Change the schedule entry of `task` (period >= 1).
    pub fn set_spec(&mut self, task: TaskId, spec: TaskSpec) {
        self.specs[task.index()] = TaskSpec {
            period_frames: spec.period_frames.max(1),
            ..spec
        };
    }

    /// Measured timing of `task`.
    pub fn stats(&self, task: TaskId) -> TaskStats {
        self.stats[task.index()]
    }

    /// Frames started.
    pub fn frames(&self) -> u64 {
        self.frame
    }

    /// Frames the executive missed (the main loop came too late).
    pub fn missed_frames(&self) -> u64 {
        self.missed_frames
    }

    /// Largest interval between two control law runs, us.
    pub fn max_control_gap_us(&self) -> u64 {
        self.max_control_gap_us
    }

    /// Consecutive missed frames that raise `LOOP_OVERRUN`.
    pub fn missed_frames_fault(&self) -> u32 {
        self.missed_frames_fault
    }

    /// Change how many consecutive missed frames raise `LOOP_OVERRUN` (at least 1).
    /// A board under emulation, whose host may deschedule it for milliseconds, needs
    /// more than real hardware.
    pub fn set_missed_frames_fault(&mut self, frames: u32) {
        self.missed_frames_fault = frames.max(1);
    }

    /// Whether `LOOP_OVERRUN` is due (too many consecutive missed frames).
    pub fn loop_overrun(&self) -> bool {
        self.consecutive_missed >= self.missed_frames_fault
    }

    /// Test hook: make `task` busy-wait `ns` nanoseconds (measured with the clock)
    /// in every run, to provoke overruns.
    pub fn inject_load(&mut self, task: TaskId, ns: u64) {
        self.injected_ns[task.index()] = ns;
    }

    /// When the next frame is due, us (`None` before the first [`Self::begin_frame`]).
    pub fn next_frame_us(&self) -> Option<u64> {
        self.next_frame_us
    }

    /// Start a frame if one is due at `now_us`; returns its number. Frames that
    /// passed unseen are counted as missed (the schedule is not replayed).
    pub fn begin_frame(&mut self, now_us: u64) -> Option<u64> {
        let next = *self.next_frame_us.get_or_insert(now_us);
        if now_us < next {
            return None;
        }
        let late_frames = (now_us - next) / self.frame_us;
        if late_frames > 0 {
            self.missed_frames += late_frames;
            self.consecutive_missed += late_frames as u32;
        } else {
            self.consecutive_missed = 0;
        }
        self.next_frame_us = Some(next + (late_frames + 1) * self.frame_us);
        let frame = self.frame;
        self.frame += 1;
        Some(frame)
    }

    /// Whether `task` runs in `frame`.
    pub fn due(&self, task: TaskId, frame: u64) -> bool {
        let s = self.specs[task.index()];
        frame % s.period_frames as u64 == s.offset_frames as u64 % s.period_frames as u64
    }

    /// Record the run of `task` that started at `start_ns` (reads the clock for the
    /// end; burns the injected load first).
    pub fn finish<C: Clock>(&mut self, task: TaskId, start_ns: u64, clock: &mut C) {
        let i = task.index();
        let load = self.injected_ns[i];
        if load > 0 {
            while clock.now_ns().saturating_sub(start_ns) < load {
                core::hint::spin_loop();
            }
        }
        let exec = clock.now_ns().saturating_sub(start_ns);
        let st = &mut self.stats[i];
        st.runs += 1;
        st.last_exec_ns = exec;
        st.max_exec_ns = st.max_exec_ns.max(exec);
        st.total_exec_ns = st.total_exec_ns.saturating_add(exec);
        if exec > self.specs[i].budget_ns as u64 {
            st.overruns += 1;
        }
    }

    /// Note a control law run at `now_us` (for the rate check).
    pub fn note_control(&mut self, now_us: u64) {
        if let Some(last) = self.last_control_us {
            self.max_control_gap_us = self.max_control_gap_us.max(now_us.saturating_sub(last));
        }
        self.last_control_us = Some(now_us);
    }

    /// Reset the measurements (not the schedule).
    pub fn reset_stats(&mut self) {
        self.stats = [TaskStats::default(); TASKS];
        self.max_control_gap_us = 0;
        self.missed_frames = 0;
        self.consecutive_missed = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Charge(u64);
    impl Clock for Charge {
        fn now_ns(&mut self) -> u64 {
            self.0 += 100;
            self.0
        }
    }

    #[test]
    fn frames_and_misses() {
        let mut e = Executive::new(20);
        assert_eq!(e.next_frame_us(), None);
        assert_eq!(e.begin_frame(5), Some(0));
        assert_eq!(e.next_frame_us(), Some(1005));
        assert_eq!(e.begin_frame(500), None);
        assert_eq!(e.begin_frame(1005), Some(1));
        assert_eq!(e.begin_frame(4100), Some(2));
        assert_eq!(e.missed_frames(), 2);
        // The frames passed unseen are not replayed: the next is the first one due
        // after now on the frame grid.
        assert_eq!(e.next_frame_us(), Some(5005));
        assert!(e.due(TaskId::ControlLaw, 7));
        assert!(e.due(TaskId::InfoExchange, 40));
        assert!(!e.due(TaskId::InfoExchange, 41));
    }

    #[test]
    fn injected_load_is_an_overrun() {
        let mut e = Executive::new(1);
        let mut c = Charge(0);
        e.inject_load(TaskId::InfoExchange, 300_000);
        let t0 = c.now_ns();
        e.finish(TaskId::InfoExchange, t0, &mut c);
        let s = e.stats(TaskId::InfoExchange);
        assert!(s.max_exec_ns >= 300_000 && s.overruns == 1, "{s:?}");
    }
}
