//! Self-contained HTML report pages: one file with its style, figures and script
//! inline, so it opens from disk with no network and no other file (the planner's
//! `report.html`, the run's `run.html`).
//!
//! A [`Page`] is a title and sections in order: markdown ([`Page::markdown`], tables
//! included), inline SVG figures ([`Page::figure`]) and at most one [`Player`]: a
//! sequence of SVG frames shown one at a time under a time slider with play/pause.
//! Element ids the browser test and readers rely on: `player`, `slider`, `play`,
//! `frame-label`, and `frame-K` for frame K (only the current one is displayed).
//! [`plot`] holds what the reports' plots share.

use std::fmt::Write as _;

pub mod plot;

/// Text made safe inside HTML elements and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Markdown without its first line when that is a level-1 heading (a page that gives
/// the document's title itself shows the rest).
pub fn without_title(md: &str) -> &str {
    match md.split_once('\n') {
        Some((first, rest)) if first.starts_with("# ") => rest,
        None if md.starts_with("# ") => "",
        _ => md,
    }
}

/// An SVG document as an inline element: the XML declaration and doctype dropped.
pub fn inline_svg(svg: &str) -> &str {
    svg.find("<svg").map_or(svg, |i| &svg[i..])
}

/// One frame of a [`Player`]: the time it shows and its SVG document.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// What the slider shows for it (for example `t = 1.20 s, segment 2`).
    pub label: String,
    /// The frame, an SVG document.
    pub svg: String,
}

/// Frames shown one at a time, with a slider and play/pause.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Player {
    /// The frames, in time order.
    pub frames: Vec<Frame>,
    /// Time between frames when playing, ms.
    pub frame_ms: u32,
}

/// A page being written.
#[derive(Debug, Clone)]
pub struct Page {
    title: String,
    body: String,
    has_player: bool,
}

const STYLE: &str = "body{font-family:sans-serif;margin:1.5em auto;max-width:1200px;color:#222}\
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;padding:2px 8px}\
th{background:#eee}figure{margin:1em 0}figcaption{font-size:90%;color:#555}\
svg{max-width:100%;height:auto}#player .frame{display:none}#player .frame.shown{display:block}\
#controls{display:flex;gap:1em;align-items:center;margin:.5em 0}#slider{flex:1}";

const PLAYER_SCRIPT: &str = r#"(function(){
const slider=document.getElementById('slider'),play=document.getElementById('play'),
label=document.getElementById('frame-label'),player=document.getElementById('player'),
frames=player.querySelectorAll('.frame'),ms=Number(player.dataset.frameMs)||100;
let timer=null;
function show(k){frames.forEach((f,i)=>f.classList.toggle('shown',i===k));
label.textContent=frames[k]?frames[k].dataset.label:'';slider.value=k;}
slider.addEventListener('input',()=>show(Number(slider.value)));
play.addEventListener('click',()=>{if(timer){clearInterval(timer);timer=null;play.textContent='play';return;}
play.textContent='pause';timer=setInterval(()=>{show((Number(slider.value)+1)%frames.length);},ms);});
show(0);})();"#;

impl Page {
    /// An empty page titled `title`.
    pub fn new(title: &str) -> Self {
        Page {
            title: title.to_string(),
            body: String::new(),
            has_player: false,
        }
    }

    /// A section heading (`level` 1..=6).
    pub fn heading(&mut self, level: u8, text: &str) -> &mut Self {
        let l = level.clamp(1, 6);
        let _ = writeln!(self.body, "<h{l}>{}</h{l}>", escape(text));
        self
    }

    /// Markdown (CommonMark with tables), as HTML.
    pub fn markdown(&mut self, md: &str) -> &mut Self {
        let parser = pulldown_cmark::Parser::new_ext(md, pulldown_cmark::Options::ENABLE_TABLES);
        pulldown_cmark::html::push_html(&mut self.body, parser);
        self
    }

    /// An SVG figure with a caption; `id` names it on the page.
    pub fn figure(&mut self, id: &str, caption: &str, svg: &str) -> &mut Self {
        let _ = writeln!(
            self.body,
            "<figure id=\"{}\">{}<figcaption>{}</figcaption></figure>",
            escape(id),
            inline_svg(svg),
            escape(caption)
        );
        self
    }

    /// The page's player (one per page; a second call adds nothing).
    pub fn player(&mut self, player: &Player) -> &mut Self {
        if self.has_player {
            return self;
        }
        self.has_player = true;
        let last = player.frames.len().saturating_sub(1);
        let _ = writeln!(
            self.body,
            "<div id=\"player\" data-frame-ms=\"{}\"><div id=\"controls\">\
             <button id=\"play\" type=\"button\">play</button>\
             <input id=\"slider\" type=\"range\" min=\"0\" max=\"{last}\" step=\"1\" value=\"0\">\
             <span id=\"frame-label\"></span></div>",
            player.frame_ms.max(1)
        );
        for (k, f) in player.frames.iter().enumerate() {
            let _ = writeln!(
                self.body,
                "<div class=\"frame\" id=\"frame-{k}\" data-label=\"{}\">{}</div>",
                escape(&f.label),
                inline_svg(&f.svg)
            );
        }
        self.body.push_str("</div>\n");
        self
    }

    /// The whole document.
    pub fn finish(&self) -> String {
        let script = if self.has_player {
            format!("<script>{PLAYER_SCRIPT}</script>\n")
        } else {
            String::new()
        };
        format!(
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
             <title>{}</title><style>{STYLE}</style></head>\n<body>\n{}{script}</body></html>\n",
            escape(&self.title),
            self.body
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped_and_markdown_tables_become_html_tables() {
        let mut page = Page::new("a <b> & \"c\"");
        page.markdown("| a | b |\n|---|---|\n| 1 | <2> |\n");
        let html = page.finish();
        assert!(html.contains("<title>a &lt;b&gt; &amp; &quot;c&quot;</title>"));
        assert!(html.contains("<table>"), "{html}");
        assert!(html.contains("<td>1</td>"), "{html}");
        assert!(!html.contains("<script>"), "no player, no script");
    }

    #[test]
    fn only_a_level_one_heading_is_taken_as_the_title() {
        assert_eq!(without_title("# Run report\n\ntext\n"), "\ntext\n");
        assert_eq!(without_title("## Section\ntext"), "## Section\ntext");
        assert_eq!(without_title("# Only"), "");
        assert_eq!(without_title("text"), "text");
    }

    #[test]
    fn the_player_has_one_element_per_frame_and_the_slider_spans_them() {
        let svg = |k: usize| {
            format!(
                "<?xml version=\"1.0\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\"><text>{k}</text></svg>"
            )
        };
        let frames = (0..3)
            .map(|k| Frame {
                label: format!("t = {k} s"),
                svg: svg(k),
            })
            .collect();
        let mut page = Page::new("p");
        page.player(&Player {
            frames,
            frame_ms: 50,
        });
        let html = page.finish();
        assert!(html.contains("max=\"2\""), "{html}");
        for k in 0..3 {
            assert!(html.contains(&format!("id=\"frame-{k}\"")), "{html}");
        }
        assert!(!html.contains("<?xml"), "{html}");
        assert_eq!(html.matches("<script>").count(), 1);
    }
}
