//! The keys an image trusts for plan and firmware uploads ([`upload_keys`]), from,
//! in this order (the first that gives a key wins):
//!
//! 1. the board's provisioning record: fw_cfg `opt/upload_key` and, for a key
//!    rotation, `opt/upload_key2` (each an Ed25519 public key as 64 hex digits; the
//!    QEMU stand-in for a record a production line writes into a board);
//! 2. the keys compiled into the image: the environment variable
//!    `BOARD_UPLOAD_KEYS` at build time (`cargo xtask image --key HEX[,HEX]`);
//! 3. the public development key, only in an image built with the `dev-key`
//!    feature (`cargo xtask image --dev-key`, as the test command builds them).
//!
//! Otherwise the ring is empty and the board accepts no upload at all. The node
//! announces which of these it is in its `Boot` frame and every heartbeat
//! (`protocol::messages::UploadTrust`). A compiled-in key is revoked by an image,
//! sealed with a key the board trusts, that no longer carries it; a provisioned key
//! (it wins over the compiled ones) by rewriting the board's record.

use protocol::auth::{KeyRing, PublicKey};

/// A provisioned or compiled-in key is present but not a valid Ed25519 public key
/// (the image then refuses to run rather than fall back to another key).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BadUploadKey {
    /// Where the key came from (`opt/upload_key`, `BOARD_UPLOAD_KEYS`, ...).
    pub source: &'static str,
}

/// Keys compiled into this image (`BOARD_UPLOAD_KEYS` at build time).
pub const COMPILED_KEYS: Option<&str> = option_env!("BOARD_UPLOAD_KEYS");

/// Whether this image was built to trust the development key without a provisioned
/// one (feature `dev-key`).
pub const DEVELOPMENT_BUILD: bool = cfg!(feature = "dev-key");

fn key(text: &[u8], source: &'static str) -> Result<PublicKey, BadUploadKey> {
    // fw_cfg strings may carry a trailing NUL.
    let text = text.strip_suffix(&[0]).unwrap_or(text);
    PublicKey::from_hex(text)
        .filter(PublicKey::is_valid)
        .ok_or(BadUploadKey { source })
}

fn ring(keys: [Option<PublicKey>; 2]) -> KeyRing {
    match keys {
        [Some(a), Some(b)] => KeyRing::two(a, b),
        [Some(a), None] | [None, Some(a)] => KeyRing::one(a),
        [None, None] => KeyRing::EMPTY,
    }
}

/// The ring from its sources (see the module docs): `provisioned` the two fw_cfg
/// records, `compiled` [`COMPILED_KEYS`], `development` [`DEVELOPMENT_BUILD`].
pub fn key_ring(
    provisioned: [Option<&[u8]>; 2],
    compiled: Option<&str>,
    development: bool,
) -> Result<KeyRing, BadUploadKey> {
    let [first, second] = provisioned;
    let from_record = [
        first.map(|t| key(t, "opt/upload_key")).transpose()?,
        second.map(|t| key(t, "opt/upload_key2")).transpose()?,
    ];
    if from_record.iter().any(Option::is_some) {
        return Ok(ring(from_record));
    }
    if let Some(list) = compiled.filter(|l| !l.trim().is_empty()) {
        let mut keys = [None; 2];
        let mut parts = list.split(',');
        for slot in keys.iter_mut() {
            if let Some(part) = parts.next() {
                *slot = Some(key(part.as_bytes(), "BOARD_UPLOAD_KEYS")?);
            }
        }
        if parts.next().is_some() {
            return Err(BadUploadKey {
                source: "BOARD_UPLOAD_KEYS",
            });
        }
        return Ok(ring(keys));
    }
    Ok(if development {
        KeyRing::one(protocol::auth::DEV_PUBLIC_KEY)
    } else {
        KeyRing::EMPTY
    })
}

/// This board's upload keys: fw_cfg records, then the compiled keys, then the
/// development key of a development build.
pub fn upload_keys() -> Result<KeyRing, BadUploadKey> {
    let mut first = [0u8; 80];
    let mut second = [0u8; 80];
    let read = |name: &'static str, buf: &mut [u8]| -> Result<Option<usize>, BadUploadKey> {
        match crate::fw_cfg::read_file(name, buf) {
            Ok(n) if n <= buf.len() => Ok(Some(n)),
            Ok(_) => Err(BadUploadKey { source: name }),
            Err(_) => Ok(None),
        }
    };
    let n1 = read("opt/upload_key", &mut first)?;
    let n2 = read("opt/upload_key2", &mut second)?;
    key_ring(
        [n1.map(|n| &first[..n]), n2.map(|n| &second[..n])],
        COMPILED_KEYS,
        DEVELOPMENT_BUILD,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::auth::DEV_PUBLIC_KEY;
    use protocol::messages::UploadTrust;

    // RFC 8032 test 2's public key (valid, not the development key).
    const OTHER: &str = "3d4017c3e843895a92b70aa74d1b7ebc9c982ccf2ec4968cc0cd55f12af4660c";
    const DEV: &str = "d75a980182b10ab7d54bfed3c964073a0ee172f3daa62325af021a68f707511a";

    fn other() -> PublicKey {
        PublicKey::from_hex(OTHER.as_bytes()).unwrap()
    }

    #[test]
    fn an_image_without_a_provisioned_key_trusts_nothing_unless_built_for_development() {
        assert_eq!(key_ring([None, None], None, false), Ok(KeyRing::EMPTY));
        assert_eq!(key_ring([None, None], Some(""), false), Ok(KeyRing::EMPTY));
        let dev = key_ring([None, None], None, true).unwrap();
        assert_eq!(dev, KeyRing::one(DEV_PUBLIC_KEY));
        assert_eq!(dev.trust(), UploadTrust::Development);
        assert_eq!(DEV_PUBLIC_KEY, PublicKey::from_hex(DEV.as_bytes()).unwrap());
    }

    #[test]
    fn a_provisioned_record_wins_over_compiled_keys_and_the_development_key() {
        let compiled = format!("{DEV},{OTHER}");
        let with_nul = format!("{OTHER}\0");
        let r = key_ring([Some(with_nul.as_bytes()), None], Some(&compiled), true).unwrap();
        assert_eq!(r, KeyRing::one(other()));
        assert_eq!(r.trust(), UploadTrust::Provisioned);
        // The compiled pair: a rotation from the development key to another.
        let r = key_ring([None, None], Some(&compiled), false).unwrap();
        assert_eq!(r, KeyRing::two(DEV_PUBLIC_KEY, other()));
        // The second record alone, and both records.
        let r = key_ring([None, Some(OTHER.as_bytes())], None, false).unwrap();
        assert_eq!(r, KeyRing::one(other()));
        let r = key_ring([Some(OTHER.as_bytes()), Some(DEV.as_bytes())], None, false).unwrap();
        assert_eq!(r, KeyRing::two(other(), DEV_PUBLIC_KEY));
    }

    #[test]
    fn a_bad_key_anywhere_is_refused_with_its_source() {
        let short = &OTHER[..60];
        assert_eq!(
            key_ring([Some(short.as_bytes()), None], None, true),
            Err(BadUploadKey {
                source: "opt/upload_key"
            })
        );
        assert_eq!(
            key_ring([None, Some(b"zz")], None, true),
            Err(BadUploadKey {
                source: "opt/upload_key2"
            })
        );
        let three = format!("{OTHER},{DEV},{OTHER}");
        for list in [short, "xyz", &three[..]] {
            assert_eq!(
                key_ring([None, None], Some(list), true),
                Err(BadUploadKey {
                    source: "BOARD_UPLOAD_KEYS"
                }),
                "{list}"
            );
        }
        // All zeros is not a valid point.
        let zeros = "0".repeat(64);
        assert!(key_ring([Some(zeros.as_bytes()), None], None, false).is_err());
    }
}
