"""The Julius syllable inventory (115 syllables, ASJ phonemes) and kana / romaji conversion.

A syllable is an int id into ``KANA``; a word is a tuple of ids. The paper's romaji is the
concatenation of a syllable's ASJ phonemes (``geNkaN``, ``kiqchiN``, ``teeburu``), so romaji
and phonemes come from one table.
"""

from __future__ import annotations

from spcoa_jax.errors import SpcoaError

# Transcribed from Julius's syllables_web000.htkdic (the test checks it against the file):
# kana, then its ASJ phonemes joined by "."; the markers <s>, </s>, <sp> are not syllables.
_TABLE = (
    "あ:a い:i う:u え:e お:o か:k.a き:k.i く:k.u け:k.e こ:k.o さ:s.a し:sh.i す:s.u せ:s.e "
    "そ:s.o た:t.a ち:ch.i つ:ts.u て:t.e と:t.o な:n.a に:n.i ぬ:n.u ね:n.e の:n.o は:h.a "
    "ひ:h.i ふ:f.u へ:h.e ほ:h.o ま:m.a み:m.i む:m.u め:m.e も:m.o ら:r.a り:r.i る:r.u "
    "れ:r.e ろ:r.o や:y.a ゆ:y.u よ:y.o わ:w.a を:w.o ん:N が:g.a ぎ:g.i ぐ:g.u げ:g.e ご:g.o "
    "ざ:z.a じ:j.i ず:z.u ぜ:z.e ぞ:z.o ば:b.a び:b.i ぶ:b.u べ:b.e ぼ:b.o だ:d.a で:d.e "
    "ど:d.o ぱ:p.a ぴ:p.i ぷ:p.u ぺ:p.e ぽ:p.o きゃ:ky.a きゅ:ky.u きょ:ky.o ぎゃ:gy.a "
    "ぎゅ:gy.u ぎょ:gy.o しゃ:sh.a しゅ:sh.u しょ:sh.o じゃ:j.a じゅ:j.u じょ:j.o ちゃ:ch.a "
    "ちゅ:ch.u ちょ:ch.o にゃ:ny.a にゅ:ny.u にょ:ny.o ひゃ:hy.a ひゅ:hy.u ひょ:hy.o びゃ:by.a "
    "びゅ:by.u びょ:by.o ぴゃ:py.a ぴゅ:py.u ぴょ:py.o みゃ:my.a みゅ:my.u みょ:my.o "
    "りゃ:ry.a りゅ:ry.u りょ:ry.o っ:q てぃ:t.i でぃ:d.i でゅ:dy.u とぅ:t.u どぅ:d.u ふぁ:f.a "
    "ふぃ:f.i ふぇ:f.e ふぉ:f.o ちぇ:ch.e しぇ:sh.e じぇ:j.e"
)

KANA: tuple[str, ...] = tuple(e.split(":")[0] for e in _TABLE.split())
"""Syllable id -> hiragana."""
PHONEMES: tuple[tuple[str, ...], ...] = tuple(tuple(e.split(":")[1].split(".")) for e in _TABLE.split())
"""Syllable id -> ASJ phonemes (the units of PAR, §IV-B)."""
ROMAJI: tuple[str, ...] = tuple("".join(p) for p in PHONEMES)
"""Syllable id -> the paper's romaji."""
S = len(KANA)
"""Number of syllables (115)."""
MARKERS = ("<s>", "</s>", "<sp>")
"""Recognizer markers: sentence start/end and short pause; carry no syllable."""
VOWELS = ("a", "i", "u", "e", "o")

_KANA_ID = {k: i for i, k in enumerate(KANA)}
_ROMAJI_ID = {r: i for i, r in enumerate(ROMAJI)}
# Kana the recognizer's inventory spells another way.
_ALIAS = {"ぢ": "じ", "づ": "ず", "ゔ": "ぶ", "ゐ": "い", "ゑ": "え", "ぁ": "あ", "ぃ": "い",
          "ぅ": "う", "ぇ": "え", "ぉ": "お", "ゃ": "や", "ゅ": "ゆ", "ょ": "よ", "ゎ": "わ"}


def vowel(s: int) -> str | None:
    """The syllable's vowel (None for ``N`` and ``q``)."""
    last = PHONEMES[s][-1]
    return last if last in VOWELS else None


def _hiragana(text: str) -> str:
    return "".join(chr(ord(c) - 0x60) if "ァ" <= c <= "ヶ" else c for c in text)


def kana_to_syllables(text: str, *, path=None, line=None) -> list[int]:
    """One word of kana (hiragana or katakana, ``ー`` lengthens) -> syllable ids."""
    text = _hiragana(text.strip())
    out: list[int] = []
    i = 0
    while i < len(text):
        pair = text[i:i + 2]
        if len(pair) == 2 and pair in _KANA_ID:
            out.append(_KANA_ID[pair])
            i += 2
            continue
        c = text[i]
        if c == "ー" and out and vowel(out[-1]):
            out.append(_KANA_ID[{"a": "あ", "i": "い", "u": "う", "e": "え", "o": "お"}[vowel(out[-1])]])
        elif c in _KANA_ID:
            out.append(_KANA_ID[c])
        elif c in _ALIAS:
            out.append(_KANA_ID[_ALIAS[c]])
        else:
            raise SpcoaError(f"{c!r} in {text!r} is not a kana of the syllable inventory",
                             path=path, line=line)
        i += 1
    return out


def sentence_to_words(text: str, *, path=None, line=None) -> list[tuple[int, ...]]:
    """A space-separated kana sentence -> words, each a tuple of syllable ids."""
    return [tuple(kana_to_syllables(w, path=path, line=line)) for w in text.split()]


def syllables_to_kana(word) -> str:
    return "".join(KANA[s] for s in word)


def syllables_to_romaji(word) -> str:
    return "".join(ROMAJI[s] for s in word)


def romaji_to_syllables(text: str, *, path=None, line=None) -> list[int]:
    """The paper's romaji (``kiqchiN``) -> syllable ids, longest match first."""
    out: list[int] = []
    i = 0
    while i < len(text):
        for n in (3, 2, 1):
            if text[i:i + n] in _ROMAJI_ID:
                out.append(_ROMAJI_ID[text[i:i + n]])
                i += n
                break
        else:
            raise SpcoaError(f"{text[i:]!r} of {text!r} does not spell a syllable", path=path, line=line)
    return out


def syllables_to_phonemes(word) -> list[str]:
    return [p for s in word for p in PHONEMES[s]]


ROMAJI_NOTE = "sentences read as romaji (as spcoa segment --out writes them), turned into kana"


def kana_sentences(sentences, path=None) -> tuple[tuple[str, ...], bool]:
    """(the sentences as spaced kana, whether they were romaji): kana as the datasets write
    them, or romaji as ``spcoa segment --out`` does (ASCII words, each spelled into syllables
    and written as kana). A set of both scripts is an error naming the utterance where they
    meet; an empty sentence (no transcript) is either."""
    romaji = [bool(s) and s.isascii() for s in sentences]
    kana = [bool(s) and not r for s, r in zip(sentences, romaji)]
    if any(romaji) and any(kana):
        t = max(romaji.index(True), kana.index(True))
        raise SpcoaError(f"expected every sentence in kana or every one in romaji, not both "
                         f"(utterance {t + 1} is in the other script)", path=path)
    if not any(romaji):
        return tuple(sentences), False
    return tuple(" ".join(syllables_to_kana(romaji_to_syllables(w, path=path, line=t + 1))
                          for w in s.split()) for t, s in enumerate(sentences)), True
