//! A small built-in 5×7 bitmap font for captions on pictures, so no font file is needed.
//!
//! A glyph is 7 row bytes, top row first; each row uses its low 5 bits, bit 4 (`0b10000`)
//! being the leftmost column. All printable ASCII (32–126) has a glyph, and so do a few
//! symbols the pictures use (`α β γ δ ε θ λ μ π ρ σ τ φ Θ Φ Δ Ø × ± ° ² ³ · … → ← ≈`);
//! anything else draws as a hollow box, [`PLACEHOLDER`].

use tcod_geometry::Image;

/// Columns of a glyph.
pub const GLYPH_WIDTH: usize = 5;
/// Rows of a glyph.
pub const GLYPH_HEIGHT: usize = 7;
/// Blank columns between two glyphs (before scaling).
pub const GLYPH_GAP: usize = 1;

/// The glyph of characters the font lacks: a hollow box.
pub const PLACEHOLDER: [u8; GLYPH_HEIGHT] = [
    0b11111, 0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b11111,
];

/// Glyphs of the printable ASCII characters, `' '` (32) to `'~'` (126).
#[rustfmt::skip]
const ASCII: [[u8; GLYPH_HEIGHT]; 95] = [
    [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000], // ' '
    [0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00000, 0b00100], // '!'
    [0b01010, 0b01010, 0b01010, 0b00000, 0b00000, 0b00000, 0b00000], // '"'
    [0b01010, 0b01010, 0b11111, 0b01010, 0b11111, 0b01010, 0b01010], // '#'
    [0b00100, 0b01111, 0b10100, 0b01110, 0b00101, 0b11110, 0b00100], // '$'
    [0b11000, 0b11001, 0b00010, 0b00100, 0b01000, 0b10011, 0b00011], // '%'
    [0b01100, 0b10010, 0b10100, 0b01000, 0b10101, 0b10010, 0b01101], // '&'
    [0b00100, 0b00100, 0b01000, 0b00000, 0b00000, 0b00000, 0b00000], // '\''
    [0b00010, 0b00100, 0b01000, 0b01000, 0b01000, 0b00100, 0b00010], // '('
    [0b01000, 0b00100, 0b00010, 0b00010, 0b00010, 0b00100, 0b01000], // ')'
    [0b00000, 0b00100, 0b10101, 0b01110, 0b10101, 0b00100, 0b00000], // '*'
    [0b00000, 0b00100, 0b00100, 0b11111, 0b00100, 0b00100, 0b00000], // '+'
    [0b00000, 0b00000, 0b00000, 0b00000, 0b01100, 0b00100, 0b01000], // ','
    [0b00000, 0b00000, 0b00000, 0b11111, 0b00000, 0b00000, 0b00000], // '-'
    [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b01100, 0b01100], // '.'
    [0b00000, 0b00001, 0b00010, 0b00100, 0b01000, 0b10000, 0b00000], // '/'
    [0b01110, 0b10001, 0b10011, 0b10101, 0b11001, 0b10001, 0b01110], // '0'
    [0b00100, 0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110], // '1'
    [0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b01000, 0b11111], // '2'
    [0b11111, 0b00010, 0b00100, 0b00010, 0b00001, 0b10001, 0b01110], // '3'
    [0b00010, 0b00110, 0b01010, 0b10010, 0b11111, 0b00010, 0b00010], // '4'
    [0b11111, 0b10000, 0b11110, 0b00001, 0b00001, 0b10001, 0b01110], // '5'
    [0b00110, 0b01000, 0b10000, 0b11110, 0b10001, 0b10001, 0b01110], // '6'
    [0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b01000, 0b01000], // '7'
    [0b01110, 0b10001, 0b10001, 0b01110, 0b10001, 0b10001, 0b01110], // '8'
    [0b01110, 0b10001, 0b10001, 0b01111, 0b00001, 0b00010, 0b01100], // '9'
    [0b00000, 0b01100, 0b01100, 0b00000, 0b01100, 0b01100, 0b00000], // ':'
    [0b00000, 0b01100, 0b01100, 0b00000, 0b01100, 0b00100, 0b01000], // ';'
    [0b00010, 0b00100, 0b01000, 0b10000, 0b01000, 0b00100, 0b00010], // '<'
    [0b00000, 0b00000, 0b11111, 0b00000, 0b11111, 0b00000, 0b00000], // '='
    [0b01000, 0b00100, 0b00010, 0b00001, 0b00010, 0b00100, 0b01000], // '>'
    [0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b00000, 0b00100], // '?'
    [0b01110, 0b10001, 0b00001, 0b01101, 0b10101, 0b10101, 0b01110], // '@'
    [0b01110, 0b10001, 0b10001, 0b11111, 0b10001, 0b10001, 0b10001], // 'A'
    [0b11110, 0b10001, 0b10001, 0b11110, 0b10001, 0b10001, 0b11110], // 'B'
    [0b01110, 0b10001, 0b10000, 0b10000, 0b10000, 0b10001, 0b01110], // 'C'
    [0b11100, 0b10010, 0b10001, 0b10001, 0b10001, 0b10010, 0b11100], // 'D'
    [0b11111, 0b10000, 0b10000, 0b11110, 0b10000, 0b10000, 0b11111], // 'E'
    [0b11111, 0b10000, 0b10000, 0b11110, 0b10000, 0b10000, 0b10000], // 'F'
    [0b01110, 0b10001, 0b10000, 0b10111, 0b10001, 0b10001, 0b01111], // 'G'
    [0b10001, 0b10001, 0b10001, 0b11111, 0b10001, 0b10001, 0b10001], // 'H'
    [0b01110, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110], // 'I'
    [0b00111, 0b00010, 0b00010, 0b00010, 0b00010, 0b10010, 0b01100], // 'J'
    [0b10001, 0b10010, 0b10100, 0b11000, 0b10100, 0b10010, 0b10001], // 'K'
    [0b10000, 0b10000, 0b10000, 0b10000, 0b10000, 0b10000, 0b11111], // 'L'
    [0b10001, 0b11011, 0b10101, 0b10101, 0b10001, 0b10001, 0b10001], // 'M'
    [0b10001, 0b10001, 0b11001, 0b10101, 0b10011, 0b10001, 0b10001], // 'N'
    [0b01110, 0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01110], // 'O'
    [0b11110, 0b10001, 0b10001, 0b11110, 0b10000, 0b10000, 0b10000], // 'P'
    [0b01110, 0b10001, 0b10001, 0b10001, 0b10101, 0b10010, 0b01101], // 'Q'
    [0b11110, 0b10001, 0b10001, 0b11110, 0b10100, 0b10010, 0b10001], // 'R'
    [0b01111, 0b10000, 0b10000, 0b01110, 0b00001, 0b00001, 0b11110], // 'S'
    [0b11111, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100], // 'T'
    [0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01110], // 'U'
    [0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01010, 0b00100], // 'V'
    [0b10001, 0b10001, 0b10001, 0b10101, 0b10101, 0b10101, 0b01010], // 'W'
    [0b10001, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001, 0b10001], // 'X'
    [0b10001, 0b10001, 0b10001, 0b01010, 0b00100, 0b00100, 0b00100], // 'Y'
    [0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b10000, 0b11111], // 'Z'
    [0b01110, 0b01000, 0b01000, 0b01000, 0b01000, 0b01000, 0b01110], // '['
    [0b00000, 0b10000, 0b01000, 0b00100, 0b00010, 0b00001, 0b00000], // '\\'
    [0b01110, 0b00010, 0b00010, 0b00010, 0b00010, 0b00010, 0b01110], // ']'
    [0b00100, 0b01010, 0b10001, 0b00000, 0b00000, 0b00000, 0b00000], // '^'
    [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b11111], // '_'
    [0b01000, 0b00100, 0b00010, 0b00000, 0b00000, 0b00000, 0b00000], // '`'
    [0b00000, 0b00000, 0b01110, 0b00001, 0b01111, 0b10001, 0b01111], // 'a'
    [0b10000, 0b10000, 0b10110, 0b11001, 0b10001, 0b10001, 0b11110], // 'b'
    [0b00000, 0b00000, 0b01110, 0b10000, 0b10000, 0b10001, 0b01110], // 'c'
    [0b00001, 0b00001, 0b01101, 0b10011, 0b10001, 0b10001, 0b01111], // 'd'
    [0b00000, 0b00000, 0b01110, 0b10001, 0b11111, 0b10000, 0b01110], // 'e'
    [0b00110, 0b01001, 0b01000, 0b11100, 0b01000, 0b01000, 0b01000], // 'f'
    [0b00000, 0b00000, 0b01111, 0b10001, 0b01111, 0b00001, 0b01110], // 'g'
    [0b10000, 0b10000, 0b10110, 0b11001, 0b10001, 0b10001, 0b10001], // 'h'
    [0b00100, 0b00000, 0b01100, 0b00100, 0b00100, 0b00100, 0b01110], // 'i'
    [0b00010, 0b00000, 0b00110, 0b00010, 0b00010, 0b10010, 0b01100], // 'j'
    [0b10000, 0b10000, 0b10010, 0b10100, 0b11000, 0b10100, 0b10010], // 'k'
    [0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110], // 'l'
    [0b00000, 0b00000, 0b11010, 0b10101, 0b10101, 0b10001, 0b10001], // 'm'
    [0b00000, 0b00000, 0b10110, 0b11001, 0b10001, 0b10001, 0b10001], // 'n'
    [0b00000, 0b00000, 0b01110, 0b10001, 0b10001, 0b10001, 0b01110], // 'o'
    [0b00000, 0b00000, 0b10110, 0b11001, 0b10001, 0b11110, 0b10000], // 'p'
    [0b00000, 0b00000, 0b01101, 0b10011, 0b10001, 0b01111, 0b00001], // 'q'
    [0b00000, 0b00000, 0b10110, 0b11001, 0b10000, 0b10000, 0b10000], // 'r'
    [0b00000, 0b00000, 0b01110, 0b10000, 0b01110, 0b00001, 0b11110], // 's'
    [0b01000, 0b01000, 0b11100, 0b01000, 0b01000, 0b01001, 0b00110], // 't'
    [0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b10011, 0b01101], // 'u'
    [0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b01010, 0b00100], // 'v'
    [0b00000, 0b00000, 0b10001, 0b10001, 0b10101, 0b10101, 0b01010], // 'w'
    [0b00000, 0b00000, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001], // 'x'
    [0b00000, 0b00000, 0b10001, 0b10001, 0b01111, 0b00001, 0b01110], // 'y'
    [0b00000, 0b00000, 0b11111, 0b00010, 0b00100, 0b01000, 0b11111], // 'z'
    [0b00010, 0b00100, 0b00100, 0b01000, 0b00100, 0b00100, 0b00010], // '{'
    [0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100], // '|'
    [0b01000, 0b00100, 0b00100, 0b00010, 0b00100, 0b00100, 0b01000], // '}'
    [0b00000, 0b00000, 0b01000, 0b10101, 0b00010, 0b00000, 0b00000], // '~'
];

/// The glyph of `c`: its own for printable ASCII and the symbols listed in the module
/// documentation, [`PLACEHOLDER`] for anything else (control characters included).
#[rustfmt::skip]
pub fn glyph(c: char) -> [u8; GLYPH_HEIGHT] {
    if (' '..='~').contains(&c) {
        return ASCII[c as usize - ' ' as usize];
    }
    match c {
        'α' => [0b00000, 0b00000, 0b01001, 0b10101, 0b10010, 0b10010, 0b01101],
        'β' => [0b01110, 0b10001, 0b11110, 0b10001, 0b10001, 0b11110, 0b10000],
        'γ' => [0b00000, 0b00000, 0b10001, 0b01010, 0b00100, 0b01010, 0b00100],
        'δ' => [0b00110, 0b01000, 0b00100, 0b01110, 0b10001, 0b10001, 0b01110],
        'ε' => [0b00000, 0b00000, 0b01111, 0b10000, 0b01110, 0b10000, 0b01111],
        'θ' => [0b00110, 0b01001, 0b01001, 0b01111, 0b01001, 0b01001, 0b00110],
        'λ' => [0b01000, 0b00100, 0b00100, 0b01010, 0b01010, 0b10001, 0b10001],
        'μ' | 'µ' => [0b00000, 0b00000, 0b10001, 0b10001, 0b10011, 0b11101, 0b10000],
        'π' => [0b00000, 0b00000, 0b11111, 0b01010, 0b01010, 0b01010, 0b10011],
        'ρ' => [0b00000, 0b00000, 0b01110, 0b10001, 0b10001, 0b11110, 0b10000],
        'σ' => [0b00000, 0b00000, 0b01111, 0b10010, 0b10001, 0b10001, 0b01110],
        'τ' => [0b00000, 0b00000, 0b11111, 0b00100, 0b00100, 0b00100, 0b00011],
        'φ' => [0b00100, 0b00100, 0b01110, 0b10101, 0b10101, 0b01110, 0b00100],
        'Θ' => [0b01110, 0b10001, 0b10001, 0b11111, 0b10001, 0b10001, 0b01110],
        'Φ' => [0b00100, 0b01110, 0b10101, 0b10101, 0b10101, 0b01110, 0b00100],
        'Δ' => [0b00000, 0b00100, 0b00100, 0b01010, 0b01010, 0b10001, 0b11111],
        'Ø' => [0b01101, 0b10010, 0b10101, 0b10101, 0b10101, 0b01001, 0b10110],
        '×' => [0b00000, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001, 0b00000],
        '±' => [0b00100, 0b00100, 0b11111, 0b00100, 0b00100, 0b00000, 0b11111],
        '°' => [0b01100, 0b10010, 0b10010, 0b01100, 0b00000, 0b00000, 0b00000],
        '²' => [0b01100, 0b10010, 0b00100, 0b01000, 0b11110, 0b00000, 0b00000],
        '³' => [0b11100, 0b00010, 0b01100, 0b00010, 0b11100, 0b00000, 0b00000],
        '·' => [0b00000, 0b00000, 0b00000, 0b01100, 0b01100, 0b00000, 0b00000],
        '…' => [0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b10101],
        '→' => [0b00000, 0b00100, 0b00010, 0b11111, 0b00010, 0b00100, 0b00000],
        '←' => [0b00000, 0b00100, 0b01000, 0b11111, 0b01000, 0b00100, 0b00000],
        '≈' => [0b00000, 0b01000, 0b10101, 0b00010, 0b01000, 0b10101, 0b00010],
        _ => PLACEHOLDER,
    }
}

/// Pixels across `text` drawn at `scale`: `(5 + 1)·scale` a character, less the gap after the
/// last one; 0 for empty text or scale 0.
pub fn text_width(text: &str, scale: usize) -> usize {
    let count = text.chars().count();
    if count == 0 {
        return 0;
    }
    (count * (GLYPH_WIDTH + GLYPH_GAP) - GLYPH_GAP) * scale
}

/// Pixels down a line of text at `scale`.
pub fn text_height(scale: usize) -> usize {
    GLYPH_HEIGHT * scale
}

/// Draws `text` with its top-left corner at `(x, y)`, each font pixel a `scale`×`scale`
/// square in `colour`; only the glyphs' lit pixels are written. Whatever falls outside the
/// image is cut off. Channel `k` of a lit pixel gets `colour[k]` for `k < 3` (so a
/// one-channel image gets `colour[0]`) and 255 beyond (alpha). Scale 0 draws nothing.
pub fn draw_text(
    image: &mut Image<u8>,
    x: usize,
    y: usize,
    text: &str,
    colour: [u8; 3],
    scale: usize,
) {
    let (width, height, channels) = (image.width(), image.height(), image.channels());
    if scale == 0 || channels == 0 || y >= height {
        return;
    }
    let advance = (GLYPH_WIDTH + GLYPH_GAP) * scale;
    for (i, c) in text.chars().enumerate() {
        let Some(left) = i.checked_mul(advance).and_then(|dx| dx.checked_add(x)) else {
            break;
        };
        if left >= width {
            break;
        }
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..GLYPH_WIDTH {
                if bits & (1 << (GLYPH_WIDTH - 1 - col)) == 0 {
                    continue;
                }
                let (x0, y0) = (left + col * scale, y + row * scale);
                for py in y0..(y0 + scale).min(height) {
                    for px in x0..(x0 + scale).min(width) {
                        for (k, sample) in image.pixel_mut(px, py).iter_mut().enumerate() {
                            *sample = colour.get(k).copied().unwrap_or(u8::MAX);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lit_bits(glyph: [u8; GLYPH_HEIGHT]) -> usize {
        glyph.iter().map(|row| row.count_ones() as usize).sum()
    }

    fn lit_pixels(image: &Image<u8>) -> Vec<(usize, usize)> {
        let mut lit = Vec::new();
        for y in 0..image.height() {
            for x in 0..image.width() {
                if image.pixel(x, y).iter().any(|&v| v != 0) {
                    lit.push((x, y));
                }
            }
        }
        lit
    }

    #[test]
    fn every_printable_ascii_char_has_its_own_glyph() {
        for c in ' '..='~' {
            let g = glyph(c);
            assert!(
                g.iter().all(|row| row >> GLYPH_WIDTH == 0),
                "{c:?} uses high bits"
            );
            assert_eq!(lit_bits(g) == 0, c == ' ', "{c:?} blank or not");
            assert_ne!(g, PLACEHOLDER, "{c:?} falls back to the placeholder");
        }
        let all: Vec<char> = (' '..='~').collect();
        for (i, &a) in all.iter().enumerate() {
            for &b in &all[i + 1..] {
                assert_ne!(glyph(a), glyph(b), "{a:?} and {b:?} look alike");
            }
        }
    }

    #[test]
    fn digits_and_letters_are_pairwise_distinct() {
        let sample: Vec<char> = ('0'..='9').chain('A'..='Z').chain('a'..='z').collect();
        assert_eq!(sample.len(), 62);
        let mut glyphs: Vec<[u8; GLYPH_HEIGHT]> = sample.iter().map(|&c| glyph(c)).collect();
        glyphs.sort();
        glyphs.dedup();
        assert_eq!(glyphs.len(), sample.len());
    }

    #[test]
    fn symbols_have_glyphs_and_unknowns_get_the_box() {
        for c in "αβγδεθλμπρστφΘΦΔØ×±°²³·…→←≈".chars() {
            assert_ne!(glyph(c), PLACEHOLDER, "{c:?}");
            assert!(lit_bits(glyph(c)) > 0, "{c:?}");
        }
        assert_ne!(glyph('α'), glyph('a'));
        assert_ne!(glyph('Θ'), glyph('O'));
        for c in ['\n', '\t', '\u{7f}', 'ж', '☃', '\u{10ffff}'] {
            assert_eq!(glyph(c), PLACEHOLDER, "{c:?}");
        }
    }

    #[test]
    fn text_width_follows_the_advance() {
        assert_eq!(text_width("", 1), 0);
        assert_eq!(text_width("", 3), 0);
        assert_eq!(text_width("A", 1), 5);
        assert_eq!(text_width("A", 2), 10);
        assert_eq!(text_width("AB", 1), 11);
        assert_eq!(text_width("depth", 2), (5 * 6 - 1) * 2);
        assert_eq!(text_width("αβγ", 1), 17, "counts characters, not bytes");
        assert_eq!(text_width("abc", 0), 0);
        assert_eq!(text_height(3), 21);
    }

    #[test]
    fn draw_text_sets_exactly_the_glyph_pixels() {
        for (c, scale) in [('I', 1), ('1', 1), ('I', 2), ('1', 3), ('g', 2)] {
            let (x0, y0) = (4, 3);
            let mut image = Image::new(30, 30, 3);
            draw_text(&mut image, x0, y0, &c.to_string(), [200, 100, 50], scale);
            let lit = lit_pixels(&image);
            assert_eq!(
                lit.len(),
                lit_bits(glyph(c)) * scale * scale,
                "{c:?} ×{scale}"
            );
            for &(x, y) in &lit {
                assert!(x >= x0 && x < x0 + GLYPH_WIDTH * scale, "{c:?} at x {x}");
                assert!(y >= y0 && y < y0 + GLYPH_HEIGHT * scale, "{c:?} at y {y}");
                let (col, row) = ((x - x0) / scale, (y - y0) / scale);
                assert_ne!(glyph(c)[row] & (1 << (4 - col)), 0, "{c:?} at {x},{y}");
                assert_eq!(image.pixel(x, y), &[200, 100, 50]);
            }
        }
    }

    #[test]
    fn draw_text_stays_inside_the_text_box() {
        let text = "Hi, 42%";
        let (x0, y0, scale) = (3, 2, 2);
        let mut image = Image::new(120, 30, 1);
        draw_text(&mut image, x0, y0, text, [255, 0, 0], scale);
        let lit = lit_pixels(&image);
        let expected: usize = text.chars().map(|c| lit_bits(glyph(c))).sum();
        assert_eq!(lit.len(), expected * scale * scale);
        for (x, y) in lit {
            assert!(x >= x0 && x < x0 + text_width(text, scale), "x {x}");
            assert!(y >= y0 && y < y0 + text_height(scale), "y {y}");
            assert_eq!(image.get(x, y, 0), 255, "one channel takes colour[0]");
        }
    }

    #[test]
    fn draw_text_clips_at_the_border() {
        // Partly off the right and bottom edges, entirely off, and on an empty image.
        let mut image = Image::new(8, 6, 3);
        draw_text(&mut image, 5, 3, "WWW", [255, 255, 255], 2);
        draw_text(&mut image, 100, 0, "W", [255, 255, 255], 1);
        draw_text(&mut image, 0, 100, "W", [255, 255, 255], 1);
        draw_text(
            &mut image,
            usize::MAX - 3,
            usize::MAX - 3,
            "WW",
            [9, 9, 9],
            4,
        );
        let lit = lit_pixels(&image);
        assert!(!lit.is_empty(), "the visible part is drawn");
        // What is visible matches the same text drawn on a larger image.
        let mut reference = Image::new(20, 20, 3);
        draw_text(&mut reference, 5, 3, "WWW", [255, 255, 255], 2);
        for y in 0..6 {
            for x in 0..8 {
                assert_eq!(image.pixel(x, y), reference.pixel(x, y), "at {x},{y}");
            }
        }
        let mut empty = Image::<u8>::new(0, 0, 3);
        draw_text(&mut empty, 0, 0, "abc", [1, 2, 3], 1);
        let mut four = Image::new(6, 7, 4);
        draw_text(&mut four, 0, 0, "|", [1, 2, 3], 1);
        assert_eq!(four.pixel(2, 0), &[1, 2, 3, 255]);
        assert_eq!(four.pixel(0, 0), &[0, 0, 0, 0]);
    }
}
