//! Colour themes from themes/*.toml (embedded; `GAITLAB_THEMES=<dir>` reads a folder
//! instead). Only the 16 ANSI colours, "reset" and 256-colour indexes: no true colour.

use gaitlab::error::{Error, Result};
use ratatui::style::{Color, Modifier, Style};
use serde::Deserialize;

const EMBEDDED: &[(&str, &str)] = &[
    ("dark", include_str!("../../themes/dark.toml")),
    ("light", include_str!("../../themes/light.toml")),
    ("high-contrast", include_str!("../../themes/high-contrast.toml")),
];

#[derive(Deserialize)]
struct ThemeFile {
    name: String,
    background: String,
    foreground: String,
    muted: String,
    accent: String,
    selection_fg: String,
    selection_bg: String,
    ok: String,
    warning: String,
    error: String,
    event: String,
    series: Vec<String>,
}

/// Resolved colours.
#[derive(Debug, Clone, PartialEq)]
pub struct Theme {
    pub name: String,
    pub background: Color,
    pub foreground: Color,
    pub muted: Color,
    pub accent: Color,
    pub selection_fg: Color,
    pub selection_bg: Color,
    pub ok: Color,
    pub warning: Color,
    pub error: Color,
    pub event: Color,
    pub series: Vec<Color>,
}

fn color(s: &str, what: &str, theme: &str) -> Result<Color> {
    let s = s.trim();
    if let Ok(i) = s.parse::<u8>() {
        return Ok(Color::Indexed(i));
    }
    if s.starts_with('#') {
        return Err(Error::setting(
            format!("theme {theme}: {what}"),
            "true colour (#rrggbb) is not used: give an ANSI name or a 256-colour index",
        ));
    }
    s.parse::<Color>()
        .map_err(|_| Error::setting(format!("theme {theme}: {what}"), format!("unknown colour '{s}'")))
}

impl Theme {
    /// Names of the shipped themes.
    pub fn names() -> Vec<&'static str> {
        EMBEDDED.iter().map(|(n, _)| *n).collect()
    }

    /// Load a theme by name.
    pub fn load(name: &str) -> Result<Theme> {
        let text = match std::env::var("GAITLAB_THEMES") {
            Ok(dir) => {
                let p = std::path::PathBuf::from(dir).join(format!("{name}.toml"));
                std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?
            }
            Err(_) => EMBEDDED
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, t)| t.to_string())
                .ok_or_else(|| {
                    Error::setting(
                        "theme",
                        format!("unknown theme '{name}' (themes: {})", Theme::names().join(", ")),
                    )
                })?,
        };
        Theme::parse(name, &text)
    }

    /// Parse a theme file's text.
    pub fn parse(name: &str, text: &str) -> Result<Theme> {
        let f: ThemeFile = toml::from_str(text).map_err(|e| Error::setting(format!("theme {name}"), e.to_string()))?;
        let n = &f.name;
        let series = f
            .series
            .iter()
            .enumerate()
            .map(|(i, s)| color(s, &format!("series[{i}]"), n))
            .collect::<Result<Vec<_>>>()?;
        if series.is_empty() {
            return Err(Error::setting(format!("theme {n}"), "needs at least one series colour"));
        }
        Ok(Theme {
            name: f.name.clone(),
            background: color(&f.background, "background", n)?,
            foreground: color(&f.foreground, "foreground", n)?,
            muted: color(&f.muted, "muted", n)?,
            accent: color(&f.accent, "accent", n)?,
            selection_fg: color(&f.selection_fg, "selection_fg", n)?,
            selection_bg: color(&f.selection_bg, "selection_bg", n)?,
            ok: color(&f.ok, "ok", n)?,
            warning: color(&f.warning, "warning", n)?,
            error: color(&f.error, "error", n)?,
            event: color(&f.event, "event", n)?,
            series,
        })
    }

    /// Base text style.
    pub fn base(&self) -> Style {
        Style::default().fg(self.foreground).bg(self.background)
    }
    /// Selected row.
    pub fn selected(&self) -> Style {
        Style::default()
            .fg(self.selection_fg)
            .bg(self.selection_bg)
            .add_modifier(Modifier::BOLD)
    }
    /// Colour of series `i`.
    pub fn series(&self, i: usize) -> Color {
        self.series[i % self.series.len()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_themes_load_and_have_distinct_series_colours() {
        for n in Theme::names() {
            let t = Theme::load(n).unwrap();
            assert!(t.series.len() >= 8, "{n}");
            let mut s = t.series.clone();
            s.dedup();
            assert_eq!(s.len(), t.series.len(), "{n}: repeated series colours");
            assert!(
                t.series.iter().all(|c| !matches!(c, Color::Rgb(..))),
                "{n}: no true colour"
            );
        }
        assert!(Theme::load("nope").is_err());
    }
}
