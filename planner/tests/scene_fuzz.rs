//! Scene parsing against damaged files: the example scene with random edits (bytes
//! replaced by tokens that matter to TOML and to the checks, cuts, duplicated
//! spans) is either a scene or one error line; it never panics.

use planner::scene::Scene;
use proptest::prelude::*;

const SCENE: &str = include_str!("../../examples/scenes/sphere-rotate.toml");

const TOKENS: &[&str] = &[
    "",
    "0",
    "-1",
    "1e300",
    "-1e300",
    "nan",
    "inf",
    "1e-300",
    "\"",
    "[",
    "]",
    "{",
    "}",
    "=",
    ",",
    "\n",
    "#",
    "[[grasp.contacts]]",
    "[object]",
    "x",
    "99999999999999999999",
    "0.0, 0.0",
    "true",
];

/// One edit: replace `len` bytes at `at` (both as fractions of the text) by a token.
fn edit() -> impl Strategy<Value = (f64, usize, usize)> {
    (0.0..1.0f64, 0usize..12, 0..TOKENS.len())
}

fn apply(text: &str, (at, len, token): (f64, usize, usize)) -> String {
    let mut start = ((text.len() as f64) * at) as usize;
    while !text.is_char_boundary(start) {
        start -= 1;
    }
    let mut end = (start + len).min(text.len());
    while !text.is_char_boundary(end) {
        end += 1;
    }
    format!("{}{}{}", &text[..start], TOKENS[token], &text[end..])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn a_damaged_scene_is_a_scene_or_one_error_line(edits in proptest::collection::vec(edit(), 1..4)) {
        let text = edits.into_iter().fold(SCENE.to_string(), |t, e| apply(&t, e));
        if let Err(e) = Scene::parse("damaged.toml", &text) {
            let message = e.to_string();
            prop_assert!(message.starts_with("damaged.toml"), "{message}");
            prop_assert!(!message.trim_end().contains('\n'), "{message}");
        }
    }
}
