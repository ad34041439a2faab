//! Mapping between the LMS 200 protocol's view of a scan format (`lms200`: units, measuring
//! mode, variant) and the sensor model's (`fsg_core::sensor`: range mode, variant).

use fsg_core::sensor::{FieldOfView, RangeMode, Resolution, Variant};
use lms200::{MeasuringMode, Units};

/// The sensor model's variant of a protocol variant.
pub fn core_variant(v: lms200::Variant) -> Variant {
    Variant {
        field_of_view: match v.angle {
            lms200::command::ScanAngle::Deg100 => FieldOfView::Deg100,
            lms200::command::ScanAngle::Deg180 => FieldOfView::Deg180,
        },
        resolution: match v.resolution {
            lms200::command::Resolution::Deg1 => Resolution::Deg1,
            lms200::command::Resolution::Half => Resolution::Deg0_5,
            lms200::command::Resolution::Quarter => Resolution::Deg0_25,
        },
    }
}

/// The range mode of units and a measuring mode; `None` for formats the sensor model does not
/// describe (16 distance bits, energy values, or centimetres with more than 13 bits).
pub fn range_mode(units: Units, mode: MeasuringMode) -> Option<RangeMode> {
    match (units, mode.distance_bits()) {
        (Units::Millimetres, 13) => Some(RangeMode::Mm8),
        (Units::Millimetres, 14) => Some(RangeMode::Mm16),
        (Units::Millimetres, 15) => Some(RangeMode::Mm32),
        (Units::Centimetres, 13) => Some(RangeMode::Cm80),
        _ => None,
    }
}

/// Name of a range mode as on the command line.
pub fn range_mode_name(m: RangeMode) -> &'static str {
    match m {
        RangeMode::Mm8 => "8m",
        RangeMode::Mm16 => "16m",
        RangeMode::Mm32 => "32m",
        RangeMode::Cm80 => "80m",
    }
}

/// Range mode from its command-line name.
pub fn range_mode_from_name(s: &str) -> Option<RangeMode> {
    Some(match s {
        "8m" => RangeMode::Mm8,
        "16m" => RangeMode::Mm16,
        "32m" => RangeMode::Mm32,
        "80m" => RangeMode::Cm80,
        _ => return None,
    })
}
