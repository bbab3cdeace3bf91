"""Phase-localised vision-language reasoning (design §3)."""

from __future__ import annotations
