//! Parameters through the `Application` interface.

mod common;

use common::*;
use node_shell::Application;
use protocol::messages::{NodeState, ParamError, ParamId, ParamValue};

#[test]
fn tension_bounds_gains_and_periods() {
    let mut h = Harness::new(Q0);
    let app = &mut h.app;
    let pre = NodeState::PreOperational;
    assert_eq!(
        app.read_param(ParamId::TensionMinN),
        Ok(ParamValue::F32(2.0))
    );
    assert_eq!(
        app.read_param(ParamId::TensionMaxN),
        Ok(ParamValue::F32(100.0))
    );
    app.write_param(ParamId::TensionMinN, ParamValue::F32(3.0), pre)
        .unwrap();
    assert_eq!(
        app.read_param(ParamId::TensionMinN),
        Ok(ParamValue::F32(3.0))
    );
    assert_eq!(app.controller().params().hand.tendon.t_min_n, 3.0);
    // The minimum-pretension hold (T_min + margin on n's smallest component, twice
    // that on the largest) must fit under T_max - margin.
    assert_eq!(
        app.write_param(ParamId::TensionMaxN, ParamValue::F32(20.0), pre),
        Err(ParamError::OutOfRange)
    );
    assert_eq!(
        app.write_param(ParamId::TensionMinN, ParamValue::F32(f32::NAN), pre),
        Err(ParamError::OutOfRange)
    );
    assert_eq!(
        app.write_param(ParamId::TensionMinN, ParamValue::U32(3), pre),
        Err(ParamError::WrongType)
    );
    // Motor gains per motor 0..12, locked while operational.
    app.write_param(ParamId::PositionGain(11), ParamValue::F32(60.0), pre)
        .unwrap();
    assert_eq!(
        app.read_param(ParamId::PositionGain(11)),
        Ok(ParamValue::F32(60.0))
    );
    assert_eq!(
        app.write_param(
            ParamId::VelocityGain(3),
            ParamValue::F32(0.02),
            NodeState::Operational
        ),
        Err(ParamError::WrongState)
    );
    assert_eq!(
        app.write_param(ParamId::VelocityGain(3), ParamValue::F32(-1.0), pre),
        Err(ParamError::OutOfRange)
    );
    assert_eq!(
        app.read_param(ParamId::PositionGain(12)),
        Err(ParamError::Unknown)
    );
    assert_eq!(
        app.read_param(ParamId::CurrentLimitA(0)),
        Err(ParamError::Unknown)
    );
    // Periods.
    app.write_param(ParamId::TelemetryPeriodMs, ParamValue::U32(50), pre)
        .unwrap();
    assert_eq!(
        app.read_param(ParamId::TelemetryPeriodMs),
        Ok(ParamValue::U32(50))
    );
    assert_eq!(
        app.write_param(ParamId::SyncPeriodUs, ParamValue::U32(10), pre),
        Err(ParamError::OutOfRange)
    );
    // Joint limits are read only.
    assert!(
        matches!(app.read_param(ParamId::PositionMaxRad(1)), Ok(ParamValue::F32(v)) if (v - std::f32::consts::FRAC_PI_2).abs() < 1e-3)
    );
    assert_eq!(
        app.write_param(ParamId::PositionMaxRad(1), ParamValue::F32(1.0), pre),
        Err(ParamError::ReadOnly)
    );
}

#[test]
fn tension_limits_never_widen_and_stay_put_while_the_motors_pull() {
    use node_shell::Application;
    let mut h = Harness::new(Q0);
    let app = &mut h.app;
    let pre = NodeState::PreOperational;
    let (lowest, highest) = robot_model::TENDON_TENSION_RANGE_N;
    for (id, v) in [
        (ParamId::TensionMaxN, 1.0e6),
        (ParamId::TensionMaxN, highest as f32 + 1.0),
        (ParamId::TensionMinN, lowest as f32 - 0.5),
        (ParamId::TensionMinN, -5.0),
    ] {
        assert_eq!(
            app.write_param(id, ParamValue::F32(v), pre),
            Err(ParamError::OutOfRange),
            "{id:?} {v}"
        );
    }
    let t = app.controller().params().hand.tendon;
    assert_eq!((t.t_min_n, t.t_max_n), (lowest, highest));
    app.write_param(ParamId::TensionMaxN, ParamValue::F32(80.0), pre)
        .unwrap();
    // With the motors under control, not even a narrower range.
    app.enable_drives().unwrap();
    for (id, v) in [(ParamId::TensionMaxN, 70.0), (ParamId::TensionMinN, 3.0)] {
        assert_eq!(
            app.write_param(id, ParamValue::F32(v), NodeState::Operational),
            Err(ParamError::WrongState),
            "{id:?}"
        );
    }
    assert_eq!(app.controller().params().hand.tendon.t_max_n, 80.0);
}
