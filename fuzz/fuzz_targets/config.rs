//! Fuzzes the TOML pipeline configuration as `fsg-cli --config` reads it (serde defaults, unknown
//! keys refused, then `validate`): no panic, and a configuration it accepts is written and read
//! back unchanged.
#![no_main]

use fsg_core::PipelineConfig;
use libfuzzer_sys::fuzz_target;

fn parse(text: &str) -> Option<PipelineConfig> {
    let c: PipelineConfig = toml::from_str(text).ok()?;
    c.validate().ok()?;
    Some(c)
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Some(c) = parse(text) {
        let written = toml::to_string(&c).expect("a valid configuration serialises");
        assert_eq!(parse(&written), Some(c), "{written}");
    }
});
