//! The Ubisense feed (UTF-16LE records separated by `C`), cut at an arbitrary point as TCP may,
//! then fed to the localisation of the Biennale trees with time passing.
#![no_main]
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use transhumus_proto::site::Site;
use transhumus_ubisense_protocol::record::{RecordParser, MAX_RECORD_CHARS};
use transhumus_ubisense_protocol::UwbConfig;
use transhumus_uwb::{Localisation, Output};

fn base() -> &'static (Site, UwbConfig) {
    static BASE: OnceLock<(Site, UwbConfig)> = OnceLock::new();
    BASE.get_or_init(|| {
        let site = Site::load("venice-2015").expect("built-in site");
        let config = UwbConfig::default_for(&site.hosts()).expect("default tags");
        (site, config)
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&cut, bytes)) = data.split_first() else {
        return;
    };
    let cut = (cut as usize).min(bytes.len());
    let mut whole = RecordParser::new();
    let all = whole.push(bytes);
    let mut split = RecordParser::new();
    let mut parts = split.push(&bytes[..cut]);
    parts.extend(split.push(&bytes[cut..]));
    assert_eq!(all, parts, "records depend on where the stream was cut");
    assert_eq!(whole.stats(), split.stats());
    let (site, config) = base();
    let mut localisation = Localisation::for_site(config, site, Output::Pose);
    for (k, record) in all.iter().enumerate() {
        assert!(record.tag.chars().count() <= MAX_RECORD_CHARS);
        assert!(record.x.is_finite() && record.y.is_finite() && record.a.is_finite());
        let now = k as f64 * 0.05;
        localisation.record(record, now);
        for report in localisation.tick(now) {
            if let Some(pose) = report.estimate.pose {
                assert!(pose.x.is_finite() && pose.y.is_finite(), "{pose:?}");
            }
        }
    }
});
