//! Policy-file tests: a valid file round-trips; every corruption is refused with its own
//! error.

use super::*;
use crate::observation::OBS_DIM;

/// A small but complete policy with deterministic pseudo-random weights.
fn small(encoder_dim: u32) -> Policy {
    let arch = Architecture::new(OBS_DIM as u32, encoder_dim, 4, [5, 3], ACTION_DIM as u32);
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let tensors = arch
        .tensor_specs()
        .into_iter()
        .map(|(name, shape)| {
            let n: usize = shape.iter().product();
            let v = (0..n)
                .map(|_| {
                    state = state
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    ((state >> 40) as f32 / (1u64 << 24) as f32) - 0.5
                })
                .collect();
            (name, v)
        })
        .collect();
    Policy {
        arch,
        tick_period_ns: crate::TICK_PERIOD_NS,
        layout: ObservationLayout::CURRENT,
        action: ActionSpec::default(),
        provenance: Provenance {
            command: "portpilot-trainer train".into(),
            seed: 7,
            steps: 1234,
            git_rev: "abc123".into(),
        },
        tensors,
    }
}

fn read(bytes: &[u8]) -> Result<Policy, PolicyError> {
    Policy::from_bytes(bytes, &Expect::default())
}

#[test]
fn valid_file_round_trips_with_and_without_encoder() {
    for e in [0, 6] {
        let p = small(e);
        let bytes = p.to_bytes().unwrap();
        let back = read(&bytes).unwrap();
        assert_eq!(back, p);
        assert_eq!(back.tensor("lstm.weight_hh").unwrap().len(), 16 * 4);
    }
}

#[test]
fn file_opens_as_plain_safetensors_with_documented_names_and_shapes() {
    let bytes = small(6).to_bytes().unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut names = st.names();
    names.sort();
    assert_eq!(names.len(), 14);
    assert_eq!(st.tensor("lstm.weight_ih").unwrap().shape(), &[16, 6]);
    assert_eq!(st.tensor("encoder.weight").unwrap().shape(), &[6, OBS_DIM]);
    assert_eq!(st.tensor("critic.weight").unwrap().shape(), &[1, 3]);
}

#[test]
fn every_truncation_is_refused() {
    let bytes = small(0).to_bytes().unwrap();
    for n in (0..bytes.len()).step_by(7).chain([bytes.len() - 1]) {
        let err = read(&bytes[..n]).unwrap_err();
        assert!(matches!(err, PolicyError::Header(_)), "length {n}: {err:?}");
    }
}

#[test]
fn every_bit_flip_is_refused() {
    let bytes = small(0).to_bytes().unwrap();
    let header_end = 8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    // Every bit of the length prefix and JSON header, and every 13th bit of the data.
    let bits = (0..header_end * 8).chain((header_end * 8..bytes.len() * 8).step_by(13));
    let mut checksum = 0;
    for bit in bits {
        let mut b = bytes.clone();
        b[bit / 8] ^= 1 << (bit % 8);
        let err = read(&b).expect_err(&format!("bit {bit} flipped was accepted"));
        if err == PolicyError::ChecksumMismatch {
            checksum += 1;
        }
    }
    assert!(
        checksum > 1000,
        "data flips must be caught by the checksum ({checksum})"
    );
}

#[test]
fn data_bit_flip_is_a_checksum_mismatch() {
    let mut bytes = small(0).to_bytes().unwrap();
    let n = bytes.len();
    bytes[n - 10] ^= 0x04;
    assert_eq!(read(&bytes).unwrap_err(), PolicyError::ChecksumMismatch);
}

#[test]
fn nan_weight_is_refused_by_writer_and_reader() {
    let mut p = small(0);
    p.tensors[3].1[2] = f32::NAN;
    assert_eq!(
        p.to_bytes().unwrap_err(),
        PolicyError::NonFinite {
            tensor: "fc1.weight",
            index: 2
        }
    );
    // A file with a correct checksum over a NaN weight still refuses to load.
    let bytes = p.encode();
    assert_eq!(
        read(&bytes).unwrap_err(),
        PolicyError::NonFinite {
            tensor: "fc1.weight",
            index: 2
        }
    );
    p.tensors[3].1[2] = f32::INFINITY;
    assert!(matches!(
        read(&p.encode()).unwrap_err(),
        PolicyError::NonFinite { .. }
    ));
}

#[test]
fn missing_tensor_is_refused() {
    let mut p = small(0);
    p.tensors.retain(|(n, _)| *n != "critic.bias");
    assert_eq!(
        p.to_bytes().unwrap_err(),
        PolicyError::MissingTensor("critic.bias")
    );
    assert_eq!(
        read(&p.encode()).unwrap_err(),
        PolicyError::MissingTensor("critic.bias")
    );
}

#[test]
fn unexpected_tensor_is_refused() {
    let mut p = small(0);
    p.tensors.push(("extra", vec![1.0]));
    assert_eq!(
        read(&p.encode()).unwrap_err(),
        PolicyError::UnexpectedTensors(1)
    );
}

#[test]
fn wrong_shape_is_refused() {
    // The file claims hidden 4 but stores a weight_hh of another size.
    let mut p = small(0);
    p.tensors[1].1.truncate(12);
    assert!(matches!(
        p.to_bytes().unwrap_err(),
        PolicyError::WrongShape {
            tensor: "lstm.weight_hh",
            ..
        }
    ));
    let bytes = p.encode();
    match read(&bytes).unwrap_err() {
        PolicyError::WrongShape {
            tensor,
            expected,
            got,
        } => {
            assert_eq!(tensor, "lstm.weight_hh");
            assert_eq!(
                (expected.rank, expected.dims[..2].to_vec()),
                (2, vec![16, 4])
            );
            assert_eq!((got.rank, got.dims[0]), (1, 12));
        }
        e => panic!("{e:?}"),
    }
}

#[test]
fn wrong_metadata_is_refused_each_with_its_own_error() {
    let p = small(0);
    let bytes = p.to_bytes().unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (_, md) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let base_meta = md.metadata().clone().unwrap();
    // Rebuild a file with edited metadata (and optionally a fresh checksum).
    let rebuild = |edit: &dyn Fn(&mut HashMap<String, String>), fix_sha: bool| {
        let mut meta = base_meta.clone();
        edit(&mut meta);
        let views: Vec<(String, safetensors::tensor::TensorView<'_>)> =
            st.tensors().into_iter().collect();
        if fix_sha {
            let refs: Vec<(&str, &[usize], &[u8])> = p
                .arch
                .tensor_specs()
                .iter()
                .map(|(n, _)| {
                    let v = views.iter().find(|(vn, _)| vn == n).unwrap();
                    (*n, v.1.shape(), v.1.data())
                })
                .collect();
            // Names must outlive refs: look them up from the spec list (static names).
            let sha = digest(&meta, &refs);
            meta.insert(KEY_SHA.into(), sha);
        }
        safetensors::serialize(views, Some(meta)).unwrap()
    };

    let e = read(&rebuild(
        &|m| {
            m.remove(KEY_ARCH);
        },
        false,
    ))
    .unwrap_err();
    assert_eq!(e, PolicyError::MissingMetadata(KEY_ARCH));
    let e = read(&rebuild(
        &|m| {
            m.insert(KEY_FORMAT.into(), "2".into());
        },
        true,
    ))
    .unwrap_err();
    assert_eq!(e, PolicyError::UnsupportedFormat(2));
    let e = read(&rebuild(
        &|m| {
            m.insert(KEY_LAYOUT.into(), "{not json".into());
        },
        true,
    ))
    .unwrap_err();
    assert_eq!(e, PolicyError::BadMetadata(KEY_LAYOUT));
    let e = read(&rebuild(
        &|m| {
            m.insert(KEY_TICK.into(), "fast".into());
        },
        true,
    ))
    .unwrap_err();
    assert_eq!(e, PolicyError::BadMetadata(KEY_TICK));
    // An edited provenance without a fresh checksum is corruption.
    let e = read(&rebuild(
        &|m| {
            m.insert(KEY_PROVENANCE.into(), json(&Provenance::default()));
        },
        false,
    ))
    .unwrap_err();
    assert_eq!(e, PolicyError::ChecksumMismatch);
    // A layer list that does not match the dimensions.
    let mut arch = p.arch.clone();
    arch.layers.pop();
    let e = read(&rebuild(
        &|m| {
            m.insert(KEY_ARCH.into(), json(&arch));
        },
        true,
    ))
    .unwrap_err();
    assert!(matches!(e, PolicyError::BadArchitecture(_)), "{e:?}");
}

#[test]
fn layout_and_tick_mismatches_are_refused() {
    let mut p = small(0);
    p.layout.radar_sectors = 24;
    let e = read(&p.to_bytes().unwrap()).unwrap_err();
    assert!(matches!(e, PolicyError::LayoutMismatch { .. }), "{e:?}");
    let mut p = small(0);
    p.tick_period_ns = 100_000_000;
    let bytes = p.to_bytes().unwrap();
    assert_eq!(
        read(&bytes).unwrap_err(),
        PolicyError::TickMismatch {
            file_ns: 100_000_000,
            expected_ns: crate::TICK_PERIOD_NS
        }
    );
    let any_tick = Expect {
        tick_period_ns: None,
        ..Expect::default()
    };
    assert_eq!(
        Policy::from_bytes(&bytes, &any_tick)
            .unwrap()
            .tick_period_ns,
        100_000_000
    );
}

#[test]
fn bad_action_spec_is_refused() {
    let mut p = small(0);
    p.action.surge_max = -1.0;
    assert_eq!(p.to_bytes().unwrap_err(), PolicyError::BadActionSpec);
    assert_eq!(read(&p.encode()).unwrap_err(), PolicyError::BadActionSpec);
}

#[test]
fn errors_read_as_sentences() {
    let e = PolicyError::WrongShape {
        tensor: "fc1.weight",
        expected: Shape::of(&[5, 4]),
        got: Shape::of(&[12]),
    };
    assert_eq!(
        e.to_string(),
        "tensor `fc1.weight` has shape [12], architecture needs [5, 4]"
    );
}

#[test]
fn the_same_policy_always_has_the_same_bytes() {
    let p = small(6);
    let first = p.to_bytes().unwrap();
    // The safetensors writer's metadata map is ordered differently on each write: many
    // writes must still agree byte for byte.
    for _ in 0..20 {
        assert_eq!(p.to_bytes().unwrap(), first);
    }
    let n = u64::from_le_bytes(first[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&first[8..8 + n]).unwrap();
    let meta = header.find("__metadata__").unwrap();
    let keys: Vec<usize> = [KEY_ACTION, KEY_ARCH, KEY_FORMAT]
        .iter()
        .map(|k| header[meta..].find(&format!("\"{k}\"")).unwrap())
        .collect();
    assert!(
        keys.windows(2).all(|w| w[0] < w[1]),
        "sorted keys: {header}"
    );
    assert_eq!(read(&first).unwrap(), p);
}
