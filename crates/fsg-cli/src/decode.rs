//! `fsg-cli decode CAPTURE`: decode a raw LMS 200 byte capture (bytes as received from the serial
//! line) into one JSON line per telegram, ACK/NAK byte, CRC failure or skipped run, then a summary
//! line. The tool to reach for when the hardware misbehaves. The capture is streamed (a file,
//! a pipe, a FIFO or a serial device), never held whole.

use anyhow::Context;
use lms200::capture::{decode_capture_reader, CaptureItem, CaptureOptions, CaptureSummary};
use lms200::reply::{ErrorCode, Reply, Severity};
use lms200::{MeasuringMode, Units};
use serde_json::{json, Map, Value};
use std::io::{self, BufWriter, Write};
use std::path::PathBuf;

/// Arguments of `fsg-cli decode`.
#[derive(clap::Args, Debug, Clone)]
pub struct DecodeArgs {
    /// Raw byte capture (a file of bytes as received from the serial line, or a pipe).
    pub capture: PathBuf,
    /// Measuring mode (77h block D, e.g. 0 or 4) assumed for the B0h telegrams that come
    /// before the capture's first F4h/F7h configuration, which sets it from then on.
    /// Default 0 (the factory default: 13 distance bits, 8191 mm at most in mm units), with a
    /// warning on stderr when telegrams were decoded with it.
    #[arg(long)]
    pub measuring_mode: Option<u8>,
    /// Print every B0h value (raw word and range in metres) instead of a per-scan summary.
    #[arg(long)]
    pub values: bool,
}

/// Runs `decode`: prints JSON lines on standard output.
pub fn run(args: &DecodeArgs) -> anyhow::Result<()> {
    let file = std::fs::File::open(&args.capture)
        .with_context(|| format!("cannot read {}", args.capture.display()))?;
    let assumed = match args.measuring_mode {
        Some(m) => MeasuringMode::from_code(m)
            .with_context(|| format!("unknown measuring mode {m:#04x} (known: 0 to 6, 15, 63)"))?,
        None => MeasuringMode::default(),
    };
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let summary = decode_to_writer(file, assumed, args.values, &mut out)
        .with_context(|| args.capture.display().to_string())?;
    out.flush()?;
    if let Some(w) = assumed_mode_warning(&summary, assumed, args.measuring_mode.is_some()) {
        eprintln!("warning: {}: {w}", args.capture.display());
    }
    Ok(())
}

/// The warning when B0h telegrams were decoded before any F4h/F7h configuration told the
/// measuring mode and none was given: their distances may be cut to the wrong bit count.
pub fn assumed_mode_warning(
    s: &CaptureSummary,
    assumed: MeasuringMode,
    given: bool,
) -> Option<String> {
    (s.values_mode_assumed > 0 && !given).then(|| {
        format!(
            "{} B0h telegrams came before the capture's first F4h/F7h configuration, so their \
             measuring mode is unknown: they were decoded with mode {:02x}h (the factory \
             default; 13 distance bits, values above 8191 cut). --measuring-mode sets the mode \
             to assume.",
            s.values_mode_assumed,
            assumed.code()
        )
    })
}

/// Decodes the capture read from `input` and writes the JSON lines to `w`; returns the
/// summary. `assumed` is the measuring mode until the capture configures one.
pub fn decode_to_writer<R: io::Read, W: Write>(
    input: R,
    assumed: MeasuringMode,
    values: bool,
    w: &mut W,
) -> io::Result<CaptureSummary> {
    let opts = CaptureOptions {
        assumed_mode: assumed,
        ..CaptureOptions::default()
    };
    let mut err = None;
    let summary = decode_capture_reader(input, &opts, |item| {
        if err.is_none() {
            if let Err(e) = writeln!(w, "{}", item_json(&item, values)) {
                err = Some(e);
            }
        }
    })?;
    if let Some(e) = err {
        return Err(e);
    }
    writeln!(w, "{}", summary_json(&summary))?;
    Ok(summary)
}

fn hex(b: &[u8]) -> String {
    b.iter()
        .map(|x| format!("{x:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn ascii(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn code_name(c: ErrorCode) -> &'static str {
    match c {
        ErrorCode::NoEcho => "no_echo",
        ErrorCode::Dazzling => "dazzling",
        ErrorCode::OperationOverflow => "operation_overflow",
        ErrorCode::LowSignalToNoise => "low_snr",
        ErrorCode::ChannelError => "channel_error",
        ErrorCode::OutOfRange => "out_of_range",
        ErrorCode::Unnamed(_) => "unnamed_code",
    }
}

fn units_name(u: Units) -> &'static str {
    match u {
        Units::Centimetres => "cm",
        Units::Millimetres => "mm",
    }
}

/// The JSON object of one capture item.
pub fn item_json(item: &CaptureItem<'_>, values: bool) -> Value {
    match item {
        CaptureItem::Ack { offset } => json!({"offset": offset, "type": "ack"}),
        CaptureItem::Nak { offset } => json!({"offset": offset, "type": "nak"}),
        CaptureItem::Skipped { offset, count } => {
            json!({"offset": offset, "type": "skipped", "bytes": count})
        }
        CaptureItem::CrcError {
            offset,
            computed,
            received,
        } => json!({
            "offset": offset, "type": "crc_error",
            "computed": format!("{computed:04x}"), "received": format!("{received:04x}"),
        }),
        CaptureItem::Telegram {
            offset,
            telegram,
            reply,
            mode,
            mode_known,
        } => {
            let mut o = Map::new();
            o.insert("offset".into(), json!(offset));
            o.insert("type".into(), json!("telegram"));
            o.insert("code".into(), json!(format!("{:02x}", telegram.code())));
            o.insert("address".into(), json!(telegram.lms_address()));
            o.insert("length".into(), json!(telegram.as_bytes().len()));
            match reply {
                Err(e) => {
                    o.insert("name".into(), json!("malformed"));
                    o.insert("error".into(), json!(crate::errors::with_causes(&e)));
                    o.insert("data".into(), json!(hex(telegram.data())));
                }
                Ok(r) => {
                    let s = r.status;
                    o.insert(
                        "status".into(),
                        json!({
                            "byte": format!("{:02x}", s.0),
                            "severity": match s.severity() {
                                Severity::Ok => "ok".to_owned(),
                                Severity::Info => "info".to_owned(),
                                Severity::Warning => "warning".to_owned(),
                                Severity::Error => "error".to_owned(),
                                Severity::Fatal => "fatal".to_owned(),
                                Severity::Undefined(n) => format!("undefined_{n}"),
                            },
                            "pollution": s.pollution(),
                            "implausible": s.implausible(),
                        }),
                    );
                    let (name, mut fields) = reply_fields(&r.reply, *mode, values);
                    if matches!(r.reply, Reply::Values(_)) {
                        fields["measuring_mode_assumed"] = json!(!mode_known);
                    }
                    o.insert("name".into(), json!(name));
                    o.insert("fields".into(), fields);
                }
            }
            Value::Object(o)
        }
    }
}

fn reply_fields(r: &Reply<'_>, mode: MeasuringMode, values: bool) -> (&'static str, Value) {
    match r {
        Reply::PowerOn(s) => ("power_on", json!({"text": ascii(s)})),
        Reply::ResetAck => ("reset_ack", json!({})),
        Reply::IncorrectCommand => ("incorrect_command", json!({})),
        Reply::ModeChange { result } => {
            ("mode_change", json!({"result": result, "ok": *result == 0}))
        }
        Reply::Values(m) => {
            let mut f = Map::new();
            f.insert("count".into(), json!(m.len()));
            f.insert("units".into(), json!(units_name(m.units)));
            f.insert("measuring_mode".into(), json!(mode.code()));
            f.insert(
                "partial_deg".into(),
                json!(m.partial.map(|p| p.offset_deg())),
            );
            f.insert(
                "realtime".into(),
                json!(m.realtime.map(|(s, t)| json!({"scan": s, "telegram": t}))),
            );
            let vals: Vec<_> = m.values(mode).collect();
            let mut codes = Map::new();
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for v in &vals {
                match v.metres(m.units) {
                    Ok(x) => {
                        lo = lo.min(x);
                        hi = hi.max(x);
                    }
                    Err(c) => {
                        let e = codes.entry(code_name(c)).or_insert(json!(0));
                        *e = json!(e.as_u64().unwrap_or(0) + 1);
                    }
                }
            }
            f.insert("invalid".into(), Value::Object(codes));
            if lo.is_finite() {
                f.insert("min_m".into(), json!(lo));
                f.insert("max_m".into(), json!(hi));
            }
            if values {
                f.insert(
                    "raw".into(),
                    json!(vals.iter().map(|v| v.raw).collect::<Vec<_>>()),
                );
                f.insert(
                    "range_m".into(),
                    json!(vals
                        .iter()
                        .map(|v| v.metres(m.units).ok())
                        .collect::<Vec<_>>()),
                );
            }
            ("measured_values", Value::Object(f))
        }
        Reply::Status(s) => (
            "status",
            json!({
                "software": ascii(s.software_version()),
                "operating_mode": format!("{:02x}", s.operating_mode()),
                "device_status": s.device_status(),
                "serial": ascii(s.serial()),
                "measuring_mode": s.measuring_mode(),
                "angle_deg": s.angle_deg(),
                "resolution_cdeg": s.resolution_cdeg(),
                "baud": s.baud().map(|b| b.bits_per_second()),
                "permanent_baud": s.permanent_baud(),
                "address": s.address(),
                "units": s.units().map(units_name),
                "laser_on": s.laser_on(),
                "motor_us_per_90th": s.motor_us_per_90th(),
                "boot": ascii(s.boot_version()),
            }),
        ),
        Reply::Errors(_) => (
            "errors",
            json!({"entries": r.error_entries().map(|e| json!({
                "kind": e.kind, "historic": e.historic, "number": e.number
            })).collect::<Vec<_>>()}),
        ),
        Reply::OperatingCounters {
            hours_2h,
            switch_ons,
        } => (
            "operating_counters",
            json!({"hours": *hours_2h as u32 * 2, "switch_ons": switch_ons}),
        ),
        Reply::Type(s) => ("type", json!({"text": ascii(s)})),
        Reply::Variant {
            accepted,
            angle_deg,
            resolution_cdeg,
        } => (
            "variant",
            json!({"accepted": accepted, "angle_deg": angle_deg, "resolution_cdeg": resolution_cdeg}),
        ),
        Reply::Config(c) => ("config", config_json(c)),
        Reply::ConfigWritten { accepted, config } => (
            "config_written",
            json!({"accepted": accepted, "config": config_json(config)}),
        ),
        Reply::Other { code, data } => (
            "other",
            json!({"code": format!("{code:02x}"), "data": hex(data)}),
        ),
    }
}

fn config_json(c: &lms200::Config) -> Value {
    json!({
        "blanking_cm": c.blanking_cm,
        "stop_threshold": c.stop_threshold,
        "peak_threshold": c.peak_threshold,
        "availability": c.availability,
        "realtime_indices": c.realtime_indices(),
        "measuring_mode": c.measuring_mode,
        "units": c.unit().map(units_name),
        "multiple_evaluation": c.multiple_evaluation,
        "restart_mode": c.restart_mode,
        "restart_time": c.restart_time,
        "dazzle_evaluation": c.dazzle_evaluation,
        "raw": hex(&c.to_bytes()),
    })
}

/// The JSON summary line.
pub fn summary_json(s: &CaptureSummary) -> Value {
    json!({
        "type": "summary",
        "bytes": s.bytes,
        "telegrams": s.stats.telegrams,
        "crc_errors": s.stats.crc_errors,
        "skipped_bytes": s.stats.skipped_bytes,
        "acks": s.stats.acks,
        "naks": s.stats.naks,
        "rejected_headers": s.stats.rejected_headers,
        "malformed": s.malformed,
        "values_mode_assumed": s.values_mode_assumed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_lines_and_summary() {
        let mut bytes = vec![0x06];
        bytes.extend_from_slice(&[0x02, 0x80, 0x03, 0x00, 0xA0, 0x00, 0x10, 0x16, 0x0A]);
        bytes.extend_from_slice(&[0xFF, 0x15]);
        let mut out = Vec::new();
        let s = decode_to_writer(&bytes[..], MeasuringMode::default(), false, &mut out).unwrap();
        assert_eq!((s.stats.telegrams, s.stats.skipped_bytes), (1, 1));
        let lines: Vec<Value> = String::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines[0]["type"], "ack");
        assert_eq!(lines[1]["name"], "mode_change");
        assert_eq!(lines[1]["fields"]["ok"], true);
        assert_eq!(lines[2]["type"], "skipped");
        assert_eq!(lines[3]["type"], "nak");
        assert_eq!(lines[4]["type"], "summary");
        assert_eq!(lines[4]["telegrams"], 1);
    }
}
