//! Encode/decode cost per message type, segmentation and reassembly throughput, and
//! (printed once) the transport efficiency and bus time of a 64 KiB plan upload.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use embedded_can::{Id, StandardId};
use protocol::bittiming::{bus_time_s, frame_bits_exact, frame_bits_worst_case};
use protocol::messages::*;
use protocol::transport::{Mode, Reassembler, Segmenter};
use protocol::{Message, MessageClass};

fn samples() -> Vec<(&'static str, Message<'static>)> {
    vec![
        (
            "emergency_stop",
            Message::EmergencyStop(EmergencyStop {
                reason: StopReason::Operator,
            }),
        ),
        ("sync", Message::Sync(Sync { tick: 123_456 })),
        ("nmt", Message::Nmt(NmtCommand::EnterOperational)),
        (
            "heartbeat",
            Message::Heartbeat(Heartbeat {
                state: NodeState::Operational,
                drive: DriveState::Enabled,
                uptime_s: 3600,
                faults: Faults::NONE,
                trust: UploadTrust::Provisioned,
            }),
        ),
        (
            "setpoint_axis",
            Message::Setpoint(Setpoint::Axis {
                axis: 2,
                position_urad: 1_234_567,
                velocity_urad_s: -50_000,
            }),
        ),
        (
            "telemetry_axis",
            Message::Telemetry(Telemetry::Axis {
                axis: 1,
                position_urad: -765_432,
                velocity_urad_s: 1000,
                current_ma: 1500,
            }),
        ),
        (
            "telemetry_tendons",
            Message::Telemetry(Telemetry::Tendons {
                finger: 2,
                tension_cn: [500, 800, 650, 1200],
            }),
        ),
        (
            "exec_command",
            Message::ExecCommand(ExecCommand::StartAtTick { tick: 5000 }),
        ),
        (
            "exec_status",
            Message::ExecStatus(ExecStatus {
                state: ExecState::Running,
                step: 42,
                tick: 5042,
            }),
        ),
        (
            "param_request",
            Message::ParamRequest(ParamRequest::Write(
                ParamId::PositionGain(1),
                ParamValue::F32(25.0),
            )),
        ),
        (
            "param_response",
            Message::ParamResponse(ParamResponse {
                id: ParamId::PositionGain(1),
                result: Ok(ParamValue::F32(25.0)),
            }),
        ),
        (
            "bulk_begin",
            Message::BulkRequest(BulkRequest::Begin {
                target: BulkTarget::Plan,
                total_len: 65536,
                crc32: 0xDEADBEEF,
            }),
        ),
        (
            "bulk_response",
            Message::BulkResponse(BulkResponse::Ack {
                stage: BulkStage::Receiving,
                next_offset: 4096,
            }),
        ),
        (
            "boot",
            Message::Boot(Boot {
                kind: NodeKind::ArcAxes,
                version: [0, 1, 0],
                trust: UploadTrust::Provisioned,
            }),
        ),
    ]
}

fn codec(c: &mut Criterion) {
    let mut group = c.benchmark_group("codec");
    for (name, m) in samples() {
        let mut buf = [0u8; 64];
        group.bench_function(format!("encode/{name}"), |b| {
            b.iter(|| black_box(black_box(&m).encode(&mut buf).unwrap().len()))
        });
        let mut buf = [0u8; 64];
        let bytes = m.encode(&mut buf).unwrap().to_vec();
        let class = m.class();
        group.bench_function(format!("decode/{name}"), |b| {
            b.iter(|| black_box(Message::decode(class, black_box(&bytes)).unwrap()))
        });
    }
    group.finish();
}

/// Frames (data, without FC) of an upload of `content` in `chunk` byte chunks.
fn upload_frames(content: &[u8], chunk: usize) -> Vec<Vec<u8>> {
    let mut frames = Vec::new();
    let mut buf = vec![0u8; chunk + 64];
    for (i, part) in content.chunks(chunk).enumerate() {
        let m = Message::BulkRequest(BulkRequest::Chunk {
            offset: (i * chunk) as u32,
            data: part,
        });
        let bytes = m.encode(&mut buf).unwrap().to_vec();
        let mut seg = Segmenter::new(&bytes, Mode::Stream).unwrap();
        while let Some(f) = seg.poll_frame(0).unwrap() {
            frames.push(f.as_slice().to_vec());
        }
    }
    frames
}

fn transport(c: &mut Criterion) {
    let content: Vec<u8> = (0..65536u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8)
        .collect();
    let id = Id::Standard(StandardId::new(0x505).unwrap());
    let fc_id = Id::Standard(StandardId::new(0x585).unwrap());
    for (chunk, window) in [(1024, 8u32), (2048, 8), (2048, 32)] {
        let frames = upload_frames(&content, chunk);
        let data_bytes: usize = frames.iter().map(Vec::len).sum();
        let bits: u64 = frames.iter().map(|f| frame_bits_exact(id, f) as u64).sum();
        let worst: u64 = frames
            .iter()
            .map(|f| frame_bits_worst_case(false, f.len()) as u64)
            .sum();
        // One 3-byte flow control frame per window, plus one after each first frame.
        let chunks = content.len().div_ceil(chunk) as u64;
        let fc_frames = frames.len() as u64 / window as u64 + chunks;
        let fc_bits = fc_frames * frame_bits_worst_case(false, 3) as u64;
        println!(
            "64 KiB plan, chunk {chunk} B, window {window}: {} data frames, {} data bytes, efficiency {:.3} \
             (payload/data bytes), {:.3} with flow control; bus time at 1 Mbit/s {:.1} ms exact stuffing, \
             {:.1} ms worst case (+{:.1} ms flow control)",
            frames.len(),
            data_bytes,
            content.len() as f64 / data_bytes as f64,
            content.len() as f64 / (data_bytes as u64 + fc_frames * 3) as f64,
            bus_time_s(bits, 1_000_000) * 1e3,
            bus_time_s(worst, 1_000_000) * 1e3,
            bus_time_s(fc_bits, 1_000_000) * 1e3,
        );
    }
    let _ = fc_id;
    let mut group = c.benchmark_group("transport");
    let msg = &content[..2048];
    group.bench_function("segment_2KiB", |b| {
        b.iter(|| {
            let mut seg = Segmenter::new(black_box(msg), Mode::Stream).unwrap();
            let mut n = 0;
            while let Some(f) = seg.poll_frame(0).unwrap() {
                n += f.as_slice().len();
            }
            black_box(n)
        })
    });
    let mut seg = Segmenter::new(msg, Mode::Stream).unwrap();
    let frames: Vec<_> = std::iter::from_fn(|| seg.poll_frame(0).unwrap()).collect();
    group.bench_function("reassemble_2KiB", |b| {
        let mut rx = Reassembler::<2100>::new();
        b.iter(|| {
            let mut out = None;
            for f in &frames {
                out = rx.push(black_box(f.as_slice()), 0).unwrap();
            }
            black_box(out)
        })
    });
    group.finish();
    let _ = MessageClass::BulkToNode;
}

criterion_group!(benches, codec, transport);
criterion_main!(benches);
