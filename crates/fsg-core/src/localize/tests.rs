use super::*;

fn room(n: usize) -> Vec<Vector2<f64>> {
    // A 6 × 4 m room with a pillar, points every 2.5 cm.
    let mut v = Vec::new();
    for k in 0..n {
        let s = k as f64 * 0.025;
        if s <= 6.0 {
            v.push(Vector2::new(s, 0.0));
            v.push(Vector2::new(s, 4.0));
        }
        if s <= 4.0 {
            v.push(Vector2::new(0.0, s));
            v.push(Vector2::new(6.0, s));
        }
        if s <= 0.4 {
            v.push(Vector2::new(4.0 + s, 1.0));
            v.push(Vector2::new(4.0, 1.0 + s));
        }
    }
    v
}

#[test]
fn defaults_are_valid_and_bad_values_are_refused() {
    LocalizerConfig::default().validate().unwrap();
    MapCloudConfig::default().validate().unwrap();
    let c = LocalizerConfig {
        track_min_score: 1.5,
        ..LocalizerConfig::default()
    };
    assert_eq!(
        c.validate().unwrap_err().parameter,
        "localize.track_min_score"
    );
    let c = MapCloudConfig {
        min_hits: 0,
        ..MapCloudConfig::default()
    };
    assert!(c.validate().is_err());
}

#[test]
fn a_bad_map_is_an_error_not_a_panic() {
    let p = PipelineConfig::default();
    let c = LocalizerConfig::default();
    assert!(matches!(
        Localizer::new(c, &p, &[]),
        Err(LocalizeError::MapTooSmall { points: 0 })
    ));
    let mut m = room(300);
    m[3].x = f64::NAN;
    assert_eq!(
        Localizer::new(c, &p, &m).unwrap_err(),
        LocalizeError::NotFinite
    );
    let far = vec![Vector2::new(0.0, 0.0), Vector2::new(1000.0, 0.0)]
        .into_iter()
        .chain(room(300))
        .collect::<Vec<_>>();
    assert!(matches!(
        Localizer::new(c, &p, &far),
        Err(LocalizeError::MapTooLarge { .. })
    ));
}

#[test]
fn the_cloud_keeps_static_points_only() {
    let mut b = MapCloudBuilder::new(MapCloudConfig {
        min_hits: 1,
        ..MapCloudConfig::default()
    })
    .unwrap();
    let ranges = [1.0f32, 2.0, f32::NAN, 3.0];
    // Beams 0 and 3 static.
    assert!(b.add_scan(&Pose2::IDENTITY, 0.0, 0.1, &ranges, &[0b1001]));
    // Too close to the last keyframe: not used.
    assert!(!b.add_scan(&Pose2::new(0.01, 0.0, 0.0), 0.0, 0.1, &ranges, &[0b1111]));
    let c = b.cloud();
    assert_eq!(c.len(), 2);
    assert!(c.iter().any(|p| (p - Vector2::new(1.0, 0.0)).norm() < 1e-9));
    assert_eq!(b.keyframes(), 1);
}
