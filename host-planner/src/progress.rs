//! Progress bars on a terminal (stderr), nothing when stderr is not one.

use std::io::{self, IsTerminal};

use indicatif::{ProgressBar, ProgressStyle};

/// The style of a byte progress bar.
pub fn bytes_style() -> ProgressStyle {
    ProgressStyle::with_template("{msg:32} [{bar:40}] {bytes}/{total_bytes}")
        .expect("static template")
        .progress_chars("=> ")
}

/// A byte progress bar on a terminal, nothing otherwise.
pub fn bytes_bar() -> Option<ProgressBar> {
    styled(bytes_style())
}

/// A bar with `style` on a terminal, nothing otherwise.
pub fn styled(style: ProgressStyle) -> Option<ProgressBar> {
    io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(0);
        bar.set_style(style);
        bar
    })
}

/// A warning line on stderr, in bold red on a terminal; above `bar` when there is
/// one, so the bar stays whole.
pub fn warn(bar: &Option<ProgressBar>, text: &str) {
    let line = if io::stderr().is_terminal() {
        format!("\x1b[1;31m{text}\x1b[0m")
    } else {
        text.to_string()
    };
    match bar {
        Some(bar) => bar.println(line),
        None => eprintln!("{line}"),
    }
}

/// Set `bar` (if any) to `done` of `total` with `message`.
pub fn show(
    bar: &Option<ProgressBar>,
    message: impl Into<std::borrow::Cow<'static, str>>,
    done: usize,
    total: usize,
) {
    if let Some(bar) = bar {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(message);
    }
}

/// Clear `bar` (if any) from the terminal.
pub fn finish(bar: Option<ProgressBar>) {
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
}
