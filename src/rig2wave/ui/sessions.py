"""Browser sessions of the web app: one private work folder each, removed after ``ttl_s`` idle seconds.

A session is named by a random token (``secrets.token_urlsafe``, 32 bytes) kept in a cookie; its folder
is ``root/<sha256(token)[:32]>``, so neither the folder names nor the URLs reveal another session's
token, and every file route resolves names from a fixed list inside the caller's own folder only.
"""

from __future__ import annotations

import hashlib
import secrets
import shutil
import tempfile
import threading
import time
from pathlib import Path

from rig2wave.ui.workflow import Limits, Workspace


class SessionStore:
    """Sessions by token; ``root`` (default: a fresh temporary folder) holds their work folders."""

    def __init__(self, root: str | Path | None = None, ttl_s: float = 3600.0, limits: Limits | None = None,
                 max_sessions: int = 64) -> None:
        self._own_root = root is None
        self.root = Path(tempfile.mkdtemp(prefix="rig2wave-ui-")) if root is None else Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.ttl_s = float(ttl_s)
        self.limits = limits or Limits()
        self.max_sessions = int(max_sessions)
        self._sessions: dict[str, Workspace] = {}
        self._lock = threading.Lock()

    @staticmethod
    def _folder_name(token: str) -> str:
        return hashlib.sha256(token.encode()).hexdigest()[:32]

    def get(self, token: str | None) -> tuple[str, Workspace]:
        """(token, workspace) of a known token, else of a new session."""
        self.cleanup()
        with self._lock:
            ws = self._sessions.get(token or "")
            if ws is None:
                if len(self._sessions) >= self.max_sessions:  # the oldest idle session makes room
                    oldest = min(self._sessions, key=lambda t: self._sessions[t].touched)
                    self._drop(oldest)
                token = secrets.token_urlsafe(32)
                ws = Workspace(self.root / self._folder_name(token), self.limits)
                self._sessions[token] = ws
            ws.touched = time.time()
            return token, ws

    def _drop(self, token: str) -> None:
        ws = self._sessions.pop(token)
        shutil.rmtree(ws.folder, ignore_errors=True)

    def cleanup(self, now: float | None = None) -> list[str]:
        """Remove sessions idle for more than ttl_s (never one whose job is running); their tokens."""
        now = time.time() if now is None else now
        with self._lock:
            old = [t for t, ws in self._sessions.items()
                   if now - ws.touched > self.ttl_s and ws.progress.state != "running"]
            for t in old:
                self._drop(t)
        return old

    def close(self) -> None:
        """Remove every session folder (and the root when the store made it)."""
        with self._lock:
            for t in list(self._sessions):
                self._drop(t)
        if self._own_root:
            shutil.rmtree(self.root, ignore_errors=True)
