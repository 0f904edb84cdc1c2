//! Authenticated uploads: an Ed25519 signature trailer on bulk content.
//!
//! A signed upload's content is `payload || trailer`, uploaded with the ordinary
//! [`bulk`](crate::bulk) session (the `Begin` CRC-32 covers both). The trailer is
//! [`TRAILER_LEN`] bytes at the very end:
//!
//! | offset | bytes | field                                                  |
//! |--------|-------|--------------------------------------------------------|
//! | 0      | 4     | [`TRAILER_MAGIC`] `"VSG1"` (format version in the magic) |
//! | 4      | 1     | bulk target code ([`target_code`]: plan 0, firmware 1) |
//! | 5      | 1     | destination node id (1..=127)                          |
//! | 6      | 4     | key id: the first 4 bytes of the public key            |
//! | 10     | 4     | upload counter, u32 little endian                      |
//! | 14     | 64    | Ed25519 signature (RFC 8032, pure Ed25519)             |
//!
//! The signature covers [`SIGNATURE_DOMAIN`] `||` trailer bytes 0..14 `||` payload,
//! so target, node, key id and counter are all authenticated, and a signature made
//! for uploads can never be mistaken for one over anything else the key might sign.
//! All prefix fields have a fixed length, so the signed message is unambiguous.
//!
//! A board checks, in this order ([`open`]):
//! 1. a trailer is present (length and magic), else [`NackReason::Unsigned`];
//! 2. the key id is the board's and the signature verifies, else
//!    [`NackReason::BadSignature`] (any change to payload or trailer lands here);
//! 3. target and node are the board's and the counter is above the last accepted
//!    one, else [`NackReason::Replayed`]: authentic, but not for this place or time
//!    (an old upload again, or one sealed for another board).
//!
//! The host learns the last accepted counter from the read-only parameter
//! [`ParamId::UploadCounter`](crate::messages::ParamId::UploadCounter) and seals
//! with the next value. Counter 0 is never valid (a fresh board reports 0).
//!
//! The board only verifies (`ed25519-compact`, no_std, no allocation); signing
//! ([`seal`], [`SigningKey`]) needs the `std` feature.

use crate::NodeId;
use crate::messages::{BulkTarget, NackReason, UploadTrust};

/// First bytes of the trailer; the trailing digit is the trailer format version.
pub const TRAILER_MAGIC: [u8; 4] = *b"VSG1";
/// Domain-separation tag prefixed to every signed message.
pub const SIGNATURE_DOMAIN: &[u8] = b"hand-arm-upload-auth/v1\0";
/// Bytes of the trailer before the signature (the signed header).
pub const TRAILER_HEADER_LEN: usize = 14;
/// Ed25519 signature length.
pub const SIGNATURE_LEN: usize = 64;
/// Total trailer length.
pub const TRAILER_LEN: usize = TRAILER_HEADER_LEN + SIGNATURE_LEN;

/// The public half of the development key pair ([`DEV_SIGNING_SEED`]).
///
/// Compiled into the QEMU images and given to the simulated boards by default.
pub const DEV_PUBLIC_KEY: PublicKey = PublicKey([
    0xd7, 0x5a, 0x98, 0x01, 0x82, 0xb1, 0x0a, 0xb7, 0xd5, 0x4b, 0xfe, 0xd3, 0xc9, 0x64, 0x07, 0x3a,
    0x0e, 0xe1, 0x72, 0xf3, 0xda, 0xa6, 0x23, 0x25, 0xaf, 0x02, 0x1a, 0x68, 0xf7, 0x07, 0x51, 0x1a,
]);

/// Seed of the development signing key: **public, never for production**.
///
/// It is the secret key of RFC 8032's first Ed25519 test vector, so anybody can sign
/// with it; it exists so that the demo, the simulated boards and the QEMU tests run
/// the signed path. A real deployment configures its own key on the boards and signs
/// with `host-planner upload --key FILE`.
pub const DEV_SIGNING_SEED: [u8; 32] = [
    0x9d, 0x61, 0xb1, 0x9d, 0xef, 0xfd, 0x5a, 0x60, 0xba, 0x84, 0x4a, 0xf4, 0x92, 0xec, 0x2c, 0xc4,
    0x44, 0x49, 0xc5, 0x69, 0x7b, 0x32, 0x69, 0x19, 0x70, 0x3b, 0xac, 0x03, 0x1c, 0xae, 0x7f, 0x60,
];

/// An Ed25519 public key (32 bytes, RFC 8032 encoding) that boards verify with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PublicKey(pub [u8; 32]);

impl PublicKey {
    /// The key id carried in trailers: the first 4 bytes of the key.
    pub fn key_id(&self) -> [u8; 4] {
        [self.0[0], self.0[1], self.0[2], self.0[3]]
    }

    /// Whether the bytes encode a usable key (a canonical curve point of large
    /// order). A key failing this verifies nothing.
    pub fn is_valid(&self) -> bool {
        ed25519_compact::PublicKey::new(self.0).validate().is_ok()
    }

    /// Parse 64 hexadecimal digits (surrounding ASCII whitespace allowed).
    pub fn from_hex(text: &[u8]) -> Option<Self> {
        parse_hex32(text).map(PublicKey)
    }
}

/// How many keys a board trusts at once: its key and, while keys are rotated, the
/// successor.
pub const KEY_SLOTS: usize = 2;

/// The public keys a board accepts uploads signed with ([`KEY_SLOTS`] slots). A
/// trailer names its key by id and is verified with that key alone. An empty ring
/// accepts nothing ([`NackReason::NoKey`]).
///
/// Rotation: a board trusting `[old, new]` accepts both; once its ring holds only
/// `[new]` (a firmware image with that ring compiled in, sealed with `new`, or a
/// rewritten provisioning record) seals by `old` are refused.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct KeyRing {
    keys: [Option<PublicKey>; KEY_SLOTS],
}

impl KeyRing {
    /// No key: every upload refused.
    pub const EMPTY: KeyRing = KeyRing {
        keys: [None; KEY_SLOTS],
    };

    /// Trusting `key` alone.
    pub const fn one(key: PublicKey) -> Self {
        KeyRing {
            keys: [Some(key), None],
        }
    }

    /// Trusting `key` and `successor` (a rotation in progress). The same key twice
    /// is one key.
    pub fn two(key: PublicKey, successor: PublicKey) -> Self {
        KeyRing {
            keys: [Some(key), (successor != key).then_some(successor)],
        }
    }

    /// The keys, first slot first.
    pub fn keys(&self) -> impl Iterator<Item = &PublicKey> {
        self.keys.iter().flatten()
    }

    /// Whether no key is trusted.
    pub fn is_empty(&self) -> bool {
        self.keys().next().is_none()
    }

    /// The key whose id is `key_id`.
    pub fn for_id(&self, key_id: [u8; 4]) -> Option<&PublicKey> {
        self.keys().find(|k| k.key_id() == key_id)
    }

    /// What the ring means for uploads: [`UploadTrust::Development`] as soon as it
    /// holds the public development key (anyone can sign for such a board).
    pub fn trust(&self) -> UploadTrust {
        if self.is_empty() {
            UploadTrust::NoKey
        } else if self.keys().any(|k| *k == DEV_PUBLIC_KEY) {
            UploadTrust::Development
        } else {
            UploadTrust::Provisioned
        }
    }

    /// [`open`] with the key the trailer names: [`NackReason::NoKey`] for an empty
    /// ring, [`NackReason::BadSignature`] when no trusted key has that id.
    pub fn open<'a>(
        &self,
        target: BulkTarget,
        node: NodeId,
        last_counter: u32,
        content: &'a [u8],
    ) -> Result<Opened<'a>, NackReason> {
        let (_, trailer) = split(content).ok_or(if self.is_empty() {
            NackReason::NoKey
        } else {
            NackReason::Unsigned
        })?;
        let key = self.verifier_key(&trailer)?;
        open(key, target, node, last_counter, content)
    }

    /// The key to verify content carrying `trailer` with (see [`KeyRing::open`]).
    pub fn verifier_key(&self, trailer: &Trailer) -> Result<&PublicKey, NackReason> {
        if self.is_empty() {
            return Err(NackReason::NoKey);
        }
        self.for_id(trailer.key_id).ok_or(NackReason::BadSignature)
    }
}

/// Parse exactly 32 bytes written as 64 hex digits, ignoring surrounding whitespace.
pub fn parse_hex32(text: &[u8]) -> Option<[u8; 32]> {
    let text = text.trim_ascii();
    if text.len() != 64 {
        return None;
    }
    let digit = |c: u8| match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    };
    let mut out = [0u8; 32];
    for (i, pair) in text.chunks_exact(2).enumerate() {
        out[i] = digit(pair[0])? << 4 | digit(pair[1])?;
    }
    Some(out)
}

/// Wire code of a bulk target in the trailer and the signed message.
pub const fn target_code(target: BulkTarget) -> u8 {
    match target {
        BulkTarget::Plan => 0,
        BulkTarget::Firmware => 1,
    }
}

/// The parsed (not yet verified) trailer of a content.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Trailer {
    /// Target code ([`target_code`]).
    pub target: u8,
    /// Destination node id.
    pub node: u8,
    /// Key id ([`PublicKey::key_id`]).
    pub key_id: [u8; 4],
    /// Upload counter.
    pub counter: u32,
    /// The signature.
    pub signature: [u8; SIGNATURE_LEN],
}

impl Trailer {
    /// The signed header bytes (trailer before the signature).
    pub fn header_bytes(&self) -> [u8; TRAILER_HEADER_LEN] {
        let mut h = [0u8; TRAILER_HEADER_LEN];
        h[..4].copy_from_slice(&TRAILER_MAGIC);
        h[4] = self.target;
        h[5] = self.node;
        h[6..10].copy_from_slice(&self.key_id);
        h[10..14].copy_from_slice(&self.counter.to_le_bytes());
        h
    }
}

/// Split `content` into payload and trailer; `None` when it carries no trailer.
pub fn split(content: &[u8]) -> Option<(&[u8], Trailer)> {
    let payload_len = content.len().checked_sub(TRAILER_LEN)?;
    let (payload, t) = content.split_at(payload_len);
    if t[..4] != TRAILER_MAGIC {
        return None;
    }
    let mut key_id = [0u8; 4];
    key_id.copy_from_slice(&t[6..10]);
    let mut counter = [0u8; 4];
    counter.copy_from_slice(&t[10..14]);
    let mut signature = [0u8; SIGNATURE_LEN];
    signature.copy_from_slice(&t[TRAILER_HEADER_LEN..]);
    Some((
        payload,
        Trailer {
            target: t[4],
            node: t[5],
            key_id,
            counter: u32::from_le_bytes(counter),
            signature,
        },
    ))
}

/// A verified upload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Opened<'a> {
    /// The payload (content without trailer).
    pub payload: &'a [u8],
    /// The upload counter it was sealed with.
    pub counter: u32,
}

/// Verify a signed upload for this board: `key` is the board's key, `target` and
/// `node` where the content arrived, `last_counter` the last counter the board
/// accepted for `target` (0 when none). See the module docs for the checks' order.
pub fn open<'a>(
    key: &PublicKey,
    target: BulkTarget,
    node: NodeId,
    last_counter: u32,
    content: &'a [u8],
) -> Result<Opened<'a>, NackReason> {
    let (payload, trailer) = split(content).ok_or(NackReason::Unsigned)?;
    let mut verifier = StreamVerifier::new(key, trailer)?;
    verifier.absorb(payload);
    let counter = verifier.finish(target, node, last_counter)?;
    Ok(Opened { payload, counter })
}

/// Incremental verification of a signed upload whose payload is not in one slice
/// (a firmware image read back from flash block by block): parse the trailer with
/// [`split`] or [`parse_trailer`], feed the payload in order with
/// [`absorb`](Self::absorb), then [`finish`](Self::finish). Same checks and order
/// as [`open`].
pub struct StreamVerifier {
    state: ed25519_compact::VerifyingState,
    trailer: Trailer,
}

impl core::fmt::Debug for StreamVerifier {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("StreamVerifier")
            .field("trailer", &self.trailer)
            .finish_non_exhaustive()
    }
}

impl StreamVerifier {
    /// Start verifying content carrying `trailer` with `key`: refuses a foreign key
    /// id or a malformed signature ([`NackReason::BadSignature`]).
    pub fn new(key: &PublicKey, trailer: Trailer) -> Result<Self, NackReason> {
        if trailer.key_id != key.key_id() {
            return Err(NackReason::BadSignature);
        }
        let signature = ed25519_compact::Signature::new(trailer.signature);
        let mut state = ed25519_compact::PublicKey::new(key.0)
            .verify_incremental(&signature)
            .map_err(|_| NackReason::BadSignature)?;
        state.absorb(SIGNATURE_DOMAIN);
        state.absorb(trailer.header_bytes());
        Ok(StreamVerifier { state, trailer })
    }

    /// Feed the next payload bytes.
    pub fn absorb(&mut self, payload_part: &[u8]) {
        self.state.absorb(payload_part);
    }

    /// Check the signature over everything absorbed, then target, node and counter;
    /// returns the accepted counter.
    pub fn finish(
        self,
        target: BulkTarget,
        node: NodeId,
        last_counter: u32,
    ) -> Result<u32, NackReason> {
        self.state.verify().map_err(|_| NackReason::BadSignature)?;
        let t = self.trailer;
        if t.target != target_code(target) || t.node != node.raw() || t.counter <= last_counter {
            return Err(NackReason::Replayed);
        }
        Ok(t.counter)
    }
}

/// Parse a trailer from exactly [`TRAILER_LEN`] bytes; `None` without the magic.
pub fn parse_trailer(bytes: &[u8; TRAILER_LEN]) -> Option<Trailer> {
    split(bytes).map(|(_, t)| t)
}

/// Signing a content failed (host side).
#[cfg(feature = "std")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SealError {
    /// Counter 0 is never accepted: seal with the board's counter + 1.
    ZeroCounter,
    /// The destination is the broadcast id: every board needs its own seal.
    BroadcastNode,
}

#[cfg(feature = "std")]
impl core::fmt::Display for SealError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            SealError::ZeroCounter => "upload counter 0 is never accepted",
            SealError::BroadcastNode => "signed uploads need a node id, not broadcast",
        })
    }
}

#[cfg(feature = "std")]
impl std::error::Error for SealError {}

/// An Ed25519 signing key (host side).
#[cfg(feature = "std")]
#[derive(Clone)]
pub struct SigningKey(ed25519_compact::KeyPair);

#[cfg(feature = "std")]
impl core::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        // Never print the secret.
        write!(f, "SigningKey {{ public: {:02x?} }}", self.public_key().0)
    }
}

#[cfg(feature = "std")]
impl SigningKey {
    /// The key of a 32-byte RFC 8032 seed; `None` for the all-zero seed.
    pub fn from_seed(seed: [u8; 32]) -> Option<Self> {
        ed25519_compact::KeyPair::try_from_seed(ed25519_compact::Seed::new(seed))
            .ok()
            .map(SigningKey)
    }

    /// The development key ([`DEV_SIGNING_SEED`]): public, never for production.
    pub fn dev() -> Self {
        SigningKey(ed25519_compact::KeyPair::from_seed(
            ed25519_compact::Seed::new(DEV_SIGNING_SEED),
        ))
    }

    /// The matching public key.
    pub fn public_key(&self) -> PublicKey {
        PublicKey(*self.0.pk)
    }

    /// Deterministic RFC 8032 signature of `message`.
    pub fn sign(&self, message: &[u8]) -> [u8; SIGNATURE_LEN] {
        *self.0.sk.sign(message, None)
    }
}

/// The message a trailer's signature covers: domain tag, trailer header, payload.
#[cfg(feature = "std")]
pub fn signed_message(header: &[u8; TRAILER_HEADER_LEN], payload: &[u8]) -> std::vec::Vec<u8> {
    let mut m = std::vec::Vec::with_capacity(SIGNATURE_DOMAIN.len() + header.len() + payload.len());
    m.extend_from_slice(SIGNATURE_DOMAIN);
    m.extend_from_slice(header);
    m.extend_from_slice(payload);
    m
}

/// Seal `payload` for `target` on `node` with upload `counter`: returns
/// `payload || trailer`, the content to upload.
#[cfg(feature = "std")]
pub fn seal(
    key: &SigningKey,
    target: BulkTarget,
    node: NodeId,
    counter: u32,
    payload: &[u8],
) -> Result<std::vec::Vec<u8>, SealError> {
    if counter == 0 {
        return Err(SealError::ZeroCounter);
    }
    if node.is_broadcast() {
        return Err(SealError::BroadcastNode);
    }
    let mut trailer = Trailer {
        target: target_code(target),
        node: node.raw(),
        key_id: key.public_key().key_id(),
        counter,
        signature: [0; SIGNATURE_LEN],
    };
    let header = trailer.header_bytes();
    trailer.signature = key.sign(&signed_message(&header, payload));
    let mut content = std::vec::Vec::with_capacity(payload.len() + TRAILER_LEN);
    content.extend_from_slice(payload);
    content.extend_from_slice(&header);
    content.extend_from_slice(&trailer.signature);
    Ok(content)
}
