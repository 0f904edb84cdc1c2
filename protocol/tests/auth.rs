//! Signed uploads against independent truth: RFC 8032's test vectors, a seal recorded
//! with a second implementation (Python `cryptography`, i.e. OpenSSL), and
//! ed25519-dalek as a third implementation in property tests.

use ed25519_dalek::{Signer, Verifier};
use proptest::prelude::*;
use protocol::NodeId;
use protocol::auth::{
    DEV_PUBLIC_KEY, DEV_SIGNING_SEED, PublicKey, SealError, SigningKey, StreamVerifier,
    TRAILER_LEN, open, seal, signed_message, split,
};
use protocol::messages::{BulkTarget, NackReason};

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn arr32(s: &str) -> [u8; 32] {
    hex(s).try_into().unwrap()
}

fn node(n: u8) -> NodeId {
    NodeId::new(n).unwrap()
}

/// RFC 8032 section 7.1: TEST 1, 2, 3 and TEST SHA(abc) (secret key, public key,
/// message, signature).
const RFC8032: [(&str, &str, &str, &str); 4] = [
    (
        "9d61b19deffd5a60ba844af492ec2cc44449c5697b326919703bac031cae7f60",
        "d75a980182b10ab7d54bfed3c964073a0ee172f3daa62325af021a68f707511a",
        "",
        "e5564300c360ac729086e2cc806e828a84877f1eb8e5d974d873e065224901555fb8821590a33bacc61e39701cf9b46bd25bf5f0595bbe24655141438e7a100b",
    ),
    (
        "4ccd089b28ff96da9db6c346ec114e0f5b8a319f35aba624da8cf6ed4fb8a6fb",
        "3d4017c3e843895a92b70aa74d1b7ebc9c982ccf2ec4968cc0cd55f12af4660c",
        "72",
        "92a009a9f0d4cab8720e820b5f642540a2b27b5416503f8fb3762223ebdb69da085ac1e43e15996e458f3613d0f11d8c387b2eaeb4302aeeb00d291612bb0c00",
    ),
    (
        "c5aa8df43f9f837bedb7442f31dcb7b166d38535076f094b85ce3a2e0b4458f7",
        "fc51cd8e6218a1a38da47ed00230f0580816ed13ba3303ac5deb911548908025",
        "af82",
        "6291d657deec24024827e69c3abe01a30ce548a284743a445e3680d7db5ac3ac18ff9b538d16f290ae67f760984dc6594a7c15e9716ed28dc027beceea1ec40a",
    ),
    (
        "833fe62409237b9d62ec77587520911e9a759cec1d19755b7da901b96dca3d42",
        "ec172b93ad5e563bf4932c70e1245034c35467ef2efd4d64ebf819683467e2bf",
        "ddaf35a193617abacc417349ae20413112e6fa4e89a97ea20a9eeee64b55d39a2192992a274fc1a836ba3c23a3feebbd454d4423643ce80e2a9ac94fa54ca49f",
        "dc2a4459e7369633a52b1bf277839a00201009a3efbf3ecb69bea2186c26b58909351fc9ac90b3ecfdfbc7c66431e0303dca179c138ac17ad9bef1177331a704",
    ),
];

#[test]
fn rfc8032_test_vectors_sign_and_verify() {
    for (sk, pk, msg, sig) in RFC8032 {
        let key = SigningKey::from_seed(arr32(sk)).unwrap();
        assert_eq!(key.public_key(), PublicKey(arr32(pk)));
        assert_eq!(
            key.sign(&hex(msg)).to_vec(),
            hex(sig),
            "signature of {msg:?}"
        );
        // The verifier the boards run (the crate underneath `open`).
        let vk = ed25519_compact::PublicKey::new(arr32(pk));
        let s = ed25519_compact::Signature::from_slice(&hex(sig)).unwrap();
        assert!(vk.verify(hex(msg), &s).is_ok());
        let mut bad = hex(msg);
        bad.push(0);
        assert!(vk.verify(bad, &s).is_err());
    }
}

#[test]
fn dev_key_is_rfc8032_test_1_and_its_public_key_matches() {
    assert_eq!(DEV_SIGNING_SEED, arr32(RFC8032[0].0));
    assert_eq!(SigningKey::dev().public_key(), DEV_PUBLIC_KEY);
    assert!(DEV_PUBLIC_KEY.is_valid());
    assert_eq!(DEV_PUBLIC_KEY.key_id(), [0xd7, 0x5a, 0x98, 0x01]);
    assert_eq!(
        PublicKey::from_hex(RFC8032[0].1.as_bytes()),
        Some(DEV_PUBLIC_KEY)
    );
    assert_eq!(PublicKey::from_hex(b"d75a"), None);
    assert!(SigningKey::from_seed([0; 32]).is_none());
}

/// `payload || trailer` for payload "VPLN golden payload", plan target, node 0x11,
/// counter 7, dev key, computed by Python `cryptography` (OpenSSL) from the layout in
/// the `auth` docs, not by this crate.
const GOLDEN_SEAL: &str = "56504c4e20676f6c64656e207061796c6f6164565347310011d75a98010700000015580a3648422f0ab5e6821dad228db26573df6cc53dfe1d11218524a9b4ba4e171ba6b8067181ef24e74a6ee3416b6fa0960141201580cbb95200c20ff19801";

#[test]
fn seal_matches_the_recorded_second_implementation_bytes() {
    let payload = b"VPLN golden payload";
    let sealed = seal(&SigningKey::dev(), BulkTarget::Plan, node(0x11), 7, payload).unwrap();
    assert_eq!(sealed, hex(GOLDEN_SEAL));
    assert_eq!(sealed.len(), payload.len() + TRAILER_LEN);
    let opened = open(&DEV_PUBLIC_KEY, BulkTarget::Plan, node(0x11), 6, &sealed).unwrap();
    assert_eq!(opened.payload, payload);
    assert_eq!(opened.counter, 7);
}

fn other_key() -> SigningKey {
    SigningKey::from_seed(core::array::from_fn(|i| i as u8 + 1)).unwrap()
}

#[test]
fn every_rejection_has_its_reason() {
    let payload = b"some plan bytes".to_vec();
    let n = node(0x11);
    let sealed = seal(&SigningKey::dev(), BulkTarget::Plan, n, 5, &payload).unwrap();
    let open_plan = |content: &[u8], last| {
        open(&DEV_PUBLIC_KEY, BulkTarget::Plan, n, last, content).map(|o| o.counter)
    };
    assert!(open_plan(&sealed, 4).is_ok());
    // Unsigned: no trailer, too short, magic broken.
    assert_eq!(open_plan(&payload, 0), Err(NackReason::Unsigned));
    assert_eq!(open_plan(&[], 0), Err(NackReason::Unsigned));
    let mut no_magic = sealed.clone();
    no_magic[payload.len()] ^= 1;
    assert_eq!(open_plan(&no_magic, 0), Err(NackReason::Unsigned));
    // Wrong key: another key's seal; the right key id with another key's signature.
    let foreign = seal(&other_key(), BulkTarget::Plan, n, 5, &payload).unwrap();
    assert_eq!(open_plan(&foreign, 0), Err(NackReason::BadSignature));
    let mut spoofed_id = foreign.clone();
    spoofed_id[payload.len() + 6..payload.len() + 10].copy_from_slice(&DEV_PUBLIC_KEY.key_id());
    assert_eq!(open_plan(&spoofed_id, 0), Err(NackReason::BadSignature));
    // Tampered payload, target, node or counter byte: the signature no longer fits.
    for i in [
        0,
        payload.len() - 1,
        payload.len() + 4,
        payload.len() + 5,
        payload.len() + 10,
    ] {
        let mut t = sealed.clone();
        t[i] ^= 0x40;
        assert_eq!(open_plan(&t, 0), Err(NackReason::BadSignature), "byte {i}");
    }
    // Replayed: the same counter again or an older one; sealed for another node or
    // target (authentic, wrong place).
    assert_eq!(open_plan(&sealed, 5), Err(NackReason::Replayed));
    assert_eq!(open_plan(&sealed, 9), Err(NackReason::Replayed));
    let for_other_node = seal(
        &SigningKey::dev(),
        BulkTarget::Plan,
        node(0x12),
        6,
        &payload,
    )
    .unwrap();
    assert_eq!(open_plan(&for_other_node, 0), Err(NackReason::Replayed));
    let firmware = seal(&SigningKey::dev(), BulkTarget::Firmware, n, 6, &payload).unwrap();
    assert_eq!(open_plan(&firmware, 0), Err(NackReason::Replayed));
    assert!(open(&DEV_PUBLIC_KEY, BulkTarget::Firmware, n, 0, &firmware).is_ok());
    // A key that is not a valid point verifies nothing.
    let mut weak = sealed.clone();
    let zero_key = PublicKey([0; 32]);
    weak[payload.len() + 6..payload.len() + 10].copy_from_slice(&zero_key.key_id());
    assert!(!zero_key.is_valid());
    assert_eq!(
        open(&zero_key, BulkTarget::Plan, n, 0, &weak),
        Err(NackReason::BadSignature)
    );
    // The host refuses to seal what no board accepts.
    assert_eq!(
        seal(&SigningKey::dev(), BulkTarget::Plan, n, 0, &payload),
        Err(SealError::ZeroCounter)
    );
    assert_eq!(
        seal(
            &SigningKey::dev(),
            BulkTarget::Plan,
            NodeId::BROADCAST,
            1,
            &payload
        ),
        Err(SealError::BroadcastNode)
    );
}

fn seed() -> impl Strategy<Value = [u8; 32]> {
    any::<[u8; 32]>().prop_filter("non-zero seed", |s| s.iter().any(|&b| b != 0))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// ed25519-dalek (an independent implementation) computes the same deterministic
    /// signature over the documented signed message, and `open` accepts what dalek
    /// signed.
    #[test]
    fn seal_agrees_with_ed25519_dalek(
        seed in seed(),
        payload in proptest::collection::vec(any::<u8>(), 0..300),
        counter in 1u32..,
        n in 1u8..=127,
    ) {
        let ours = SigningKey::from_seed(seed).unwrap();
        let dalek = ed25519_dalek::SigningKey::from_bytes(&seed);
        prop_assert_eq!(ours.public_key().0, dalek.verifying_key().to_bytes());
        let sealed = seal(&ours, BulkTarget::Plan, node(n), counter, &payload).unwrap();
        let (body, trailer) = split(&sealed).unwrap();
        prop_assert_eq!(body, &payload[..]);
        let message = signed_message(&trailer.header_bytes(), &payload);
        let dalek_sig = dalek.sign(&message);
        prop_assert_eq!(dalek_sig.to_bytes(), trailer.signature);
        prop_assert!(dalek.verifying_key().verify(&message, &dalek_sig).is_ok());
        let opened = open(&ours.public_key(), BulkTarget::Plan, node(n), counter - 1, &sealed);
        prop_assert_eq!(opened.map(|o| (o.payload.to_vec(), o.counter)), Ok((payload, counter)));
    }

    /// No single change to a sealed upload (a flipped byte, a cut or an added byte)
    /// is ever accepted.
    #[test]
    fn a_mutated_seal_is_never_accepted(
        payload in proptest::collection::vec(any::<u8>(), 0..200),
        counter in 1u32..1000,
        index in any::<prop::sample::Index>(),
        flip in 1u8..,
        kind in 0u8..3,
    ) {
        let n = node(0x11);
        let sealed = seal(&SigningKey::dev(), BulkTarget::Plan, n, counter, &payload).unwrap();
        let mut m = sealed.clone();
        let i = index.index(m.len());
        match kind {
            0 => m[i] ^= flip,
            1 => { m.remove(i); }
            _ => m.insert(i, flip),
        }
        prop_assert_ne!(&m, &sealed);
        prop_assert!(open(&DEV_PUBLIC_KEY, BulkTarget::Plan, n, counter - 1, &m).is_err());
    }

    /// Streaming verification in arbitrary pieces gives the same verdict as `open`
    /// on the whole content, for a genuine seal and for one with a flipped payload
    /// byte, and a seal dalek made over the same message streams through as valid.
    #[test]
    fn streaming_verification_agrees_with_open(
        payload in proptest::collection::vec(any::<u8>(), 1..400),
        piece in 1usize..64,
        flip_at in any::<prop::sample::Index>(),
    ) {
        let n = node(0x21);
        let sealed = seal(&SigningKey::dev(), BulkTarget::Firmware, n, 5, &payload).unwrap();
        let mut damaged = sealed.clone();
        damaged[flip_at.index(payload.len())] ^= 0x40;
        for content in [&sealed, &damaged] {
            let whole = open(&DEV_PUBLIC_KEY, BulkTarget::Firmware, n, 4, content).map(|o| o.counter);
            let (body, trailer) = split(content).unwrap();
            let mut v = StreamVerifier::new(&DEV_PUBLIC_KEY, trailer).unwrap();
            for part in body.chunks(piece) {
                v.absorb(part);
            }
            prop_assert_eq!(v.finish(BulkTarget::Firmware, n, 4), whole);
        }
        prop_assert_eq!(
            open(&DEV_PUBLIC_KEY, BulkTarget::Firmware, n, 4, &damaged),
            Err(NackReason::BadSignature)
        );
        let dalek = ed25519_dalek::SigningKey::from_bytes(&DEV_SIGNING_SEED);
        let (_, trailer) = split(&sealed).unwrap();
        let dalek_sig = dalek.sign(&signed_message(&trailer.header_bytes(), &payload));
        let mut v = StreamVerifier::new(&DEV_PUBLIC_KEY, protocol::auth::Trailer {
            signature: dalek_sig.to_bytes(),
            ..trailer
        }).unwrap();
        v.absorb(&payload);
        prop_assert_eq!(v.finish(BulkTarget::Firmware, n, 4), Ok(5));
    }
}

#[test]
fn a_key_ring_verifies_with_the_key_the_trailer_names_and_an_empty_one_accepts_nothing() {
    use protocol::auth::KeyRing;
    use protocol::messages::UploadTrust;
    let n = node(0x11);
    let old = SigningKey::from_seed([0x31; 32]).unwrap();
    let new = SigningKey::from_seed([0x32; 32]).unwrap();
    let content = b"plan bytes";
    let by_old = seal(&old, BulkTarget::Plan, n, 1, content).unwrap();
    let by_new = seal(&new, BulkTarget::Plan, n, 2, content).unwrap();
    // During the rotation both keys are trusted.
    let rotating = KeyRing::two(old.public_key(), new.public_key());
    assert_eq!(
        rotating
            .open(BulkTarget::Plan, n, 0, &by_old)
            .unwrap()
            .counter,
        1
    );
    assert_eq!(
        rotating
            .open(BulkTarget::Plan, n, 1, &by_new)
            .unwrap()
            .counter,
        2
    );
    assert_eq!(rotating.trust(), UploadTrust::Provisioned);
    // After it the old key is revoked: its seal is refused, the new one still opens.
    let rotated = KeyRing::one(new.public_key());
    assert_eq!(
        rotated
            .open(BulkTarget::Plan, n, 0, &by_old)
            .map(|o| o.counter),
        Err(NackReason::BadSignature)
    );
    assert_eq!(
        rotated
            .open(BulkTarget::Plan, n, 0, &by_new)
            .unwrap()
            .counter,
        2
    );
    // A trailer naming the new key's id but signed by the old key is refused.
    let mut forged = by_old.clone();
    let at = forged.len() - protocol::auth::TRAILER_LEN + 6;
    forged[at..at + 4].copy_from_slice(&new.public_key().key_id());
    assert_eq!(
        rotating
            .open(BulkTarget::Plan, n, 0, &forged)
            .map(|o| o.counter),
        Err(NackReason::BadSignature)
    );
    // No key: nothing is accepted, signed or not.
    assert_eq!(KeyRing::EMPTY.trust(), UploadTrust::NoKey);
    for c in [&by_old[..], &content[..]] {
        assert_eq!(
            KeyRing::EMPTY
                .open(BulkTarget::Plan, n, 0, c)
                .map(|o| o.counter),
            Err(NackReason::NoKey)
        );
    }
    // Unsigned content on a board with a key.
    assert_eq!(
        rotated
            .open(BulkTarget::Plan, n, 0, content)
            .map(|o| o.counter),
        Err(NackReason::Unsigned)
    );
    // The development key makes the ring a development one.
    assert_eq!(
        KeyRing::one(DEV_PUBLIC_KEY).trust(),
        UploadTrust::Development
    );
    assert_eq!(
        KeyRing::two(new.public_key(), DEV_PUBLIC_KEY).trust(),
        UploadTrust::Development
    );
    assert_eq!(
        KeyRing::two(DEV_PUBLIC_KEY, DEV_PUBLIC_KEY).keys().count(),
        1
    );
}
