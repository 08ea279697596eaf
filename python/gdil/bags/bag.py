"""Open a ROS 1 or ROS 2 bag, list its topics, iterate the messages of a topic.

The generic part of gdil's recorded-data readers (camera frames in :mod:`gdil.io`,
teaching recordings in :mod:`gdil.learn.recording`), built on ``rosbags``
(pure Python, no ROS install): :func:`open_bag` accepts a ROS 1 ``.bag`` file
(RealSense Viewer recordings included), a ROS 2 bag directory (sqlite3 or
MCAP storage, with its ``metadata.yaml``) or a bare ``.db3`` / ``.mcap`` file.
Every failure of the underlying readers (a missing path, a truncated file, an
unknown storage, missing type definitions) becomes a one-line
:class:`BagError` that names the bag and what to change.

>>> with open_bag("run.bag") as bag:                         # doctest: +SKIP
...     print(bag.describe())
...     for m in bag.messages("/joint_states"):
...         print(m.stamp, m.msg.position)

Time stamps are nanoseconds: :attr:`Message.stamp` is the message's
``header.stamp`` when it has a header with a non-zero stamp, else the time the
recorder logged it (:attr:`Message.log_time`).
"""

from __future__ import annotations

import shutil
import sqlite3
import struct
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InvalidInputError

__all__ = [
    "STORAGES",
    "Bag",
    "BagError",
    "BagWriter",
    "Message",
    "Topic",
    "open_bag",
    "stamp_ns",
]


class BagError(InvalidInputError):
    """A bag cannot be read, or lacks a topic or message the caller needs."""


@dataclass(frozen=True)
class Topic:
    """One topic of a bag: its name, message type (``pkg/msg/Name``) and message count."""

    name: str
    msgtype: str
    count: int


@dataclass(frozen=True)
class Message:
    """One deserialised message.

    Attributes:
        topic: the topic name.
        msgtype: ``pkg/msg/Name`` (rosbags' spelling, also for ROS 1 bags).
        stamp: ``header.stamp`` in ns when the message has a non-zero one, else ``log_time``.
        log_time: when the recorder received the message (ns).
        msg: the message object (fields as in the ROS definition; ROS 1 and
            ROS 2 spell some fields differently, e.g. CameraInfo ``K`` / ``k``).
    """

    topic: str
    msgtype: str
    stamp: int
    log_time: int
    msg: Any


def stamp_ns(msg: Any) -> int | None:
    """``header.stamp`` of ``msg`` in nanoseconds, or None when it has none (or it is zero)."""
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is None:
        return None
    sec = getattr(stamp, "sec", None)
    nsec = getattr(stamp, "nanosec", None)
    if sec is None or nsec is None:
        return None
    t = int(sec) * 1_000_000_000 + int(nsec)
    return t if t > 0 else None


def _reader_errors() -> tuple[type[BaseException], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as ReaderError1
    from rosbags.rosbag2 import ReaderError as ReaderError2
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    # struct.error / EOFError / KeyError / UnicodeDecodeError: what a truncated or
    # garbled file raises from deep inside the record parsers.
    return (
        AnyReaderError,
        ReaderError1,
        ReaderError2,
        SerdeError,
        TypesysError,
        EOFError,
        OSError,
        KeyError,
        IndexError,
        UnicodeDecodeError,
        struct.error,
        sqlite3.DatabaseError,
    )


def _why(exc: BaseException) -> str:
    text = " ".join(str(a) for a in exc.args if a) or type(exc).__name__
    return text.splitlines()[0] if text else type(exc).__name__


class Bag:
    """An open bag (use :func:`open_bag`). ROS version in :attr:`ros_version` (1 or 2)."""

    def __init__(self, path: Path, reader: Any) -> None:
        self.path = path
        self._reader = reader
        self.ros_version = 2 if reader.is2 else 1
        self._errors = _reader_errors()

    # -------------------------------------------------------------- topics
    @property
    def topics(self) -> dict[str, Topic]:
        """Every topic, by name."""
        out = {}
        for name, info in self._reader.topics.items():
            out[name] = Topic(name, str(info.msgtype), int(info.msgcount))
        return out

    @property
    def message_count(self) -> int:
        return int(self._reader.message_count)

    @property
    def start_time(self) -> int:
        """Log time of the first message (ns)."""
        return int(self._reader.start_time)

    def describe(self) -> str:
        """The bag's topics, one a line: ``name  type  (count)``."""
        topics = sorted(self.topics.values(), key=lambda t: t.name)
        if not topics:
            return f"{self.path}: no topics"
        w = max(len(t.name) for t in topics)
        lines = [f"{self.path} (ROS {self.ros_version}, {self.message_count} messages):"]
        lines += [f"  {t.name:<{w}}  {t.msgtype}  ({t.count})" for t in topics]
        return "\n".join(lines)

    def topics_of_type(self, msgtypes: str | Iterable[str]) -> list[Topic]:
        """Topics whose message type is one of ``msgtypes`` (``pkg/msg/Name``), by name."""
        want = {_norm(msgtypes)} if isinstance(msgtypes, str) else {_norm(m) for m in msgtypes}
        return sorted(
            (t for t in self.topics.values() if _norm(t.msgtype) in want), key=lambda t: t.name
        )

    def require(self, topic: str, msgtypes: str | Sequence[str], *, option: str = "topic") -> Topic:
        """The topic ``topic``, checked to exist, hold messages and have one of ``msgtypes``.

        Raises:
            BagError: naming ``option`` (the argument or CLI flag that chooses the
                topic) and listing the bag's topics of the wanted types.
        """
        types = [msgtypes] if isinstance(msgtypes, str) else list(msgtypes)
        t = self.topics.get(topic)
        if t is None:
            raise BagError(
                f"{option}: {self.path} has no topic {topic!r}; {self._candidates(types)}"
            )
        if _norm(t.msgtype) not in {_norm(m) for m in types}:
            raise BagError(
                f"{option}: topic {topic!r} holds {t.msgtype}, not {' or '.join(types)}; "
                f"{self._candidates(types)}"
            )
        if t.count == 0:
            raise BagError(f"{option}: topic {topic!r} in {self.path} has no messages")
        return t

    def _candidates(self, types: Sequence[str]) -> str:
        cands = self.topics_of_type(types)
        if cands:
            return f"{' / '.join(types)} topics here: " + ", ".join(t.name for t in cands)
        names = ", ".join(sorted(self.topics)) or "none"
        return f"it has no {' / '.join(types)} topic (topics: {names})"

    # ------------------------------------------------------------ messages
    def messages(
        self,
        topics: str | Iterable[str],
        *,
        start: int | None = None,
        stop: int | None = None,
    ) -> Iterator[Message]:
        """Deserialised messages of ``topics`` in log-time order (``start``/``stop``: ns, log time).

        Raises:
            BagError: a message cannot be read (truncated or corrupt file).
        """
        names = {topics} if isinstance(topics, str) else set(topics)
        conns = [c for c in self._reader.connections if c.topic in names]
        if not conns:
            return
        it = self._reader.messages(connections=conns, start=start, stop=stop)
        while True:
            try:
                item = next(it)
            except StopIteration:
                return
            except self._errors as exc:
                raise BagError(
                    f"bag: {self.path} is damaged or truncated ({_why(exc)}); re-record or "
                    "re-index it (rosbag reindex / ros2 bag reindex)"
                ) from None
            conn, log_time, raw = item
            try:
                msg = self._reader.deserialize(raw, conn.msgtype)
            except self._errors as exc:
                raise BagError(
                    f"bag: a {conn.msgtype} message on {conn.topic!r} in {self.path} cannot be "
                    f"decoded ({_why(exc)})"
                ) from None
            st = stamp_ns(msg)
            yield Message(conn.topic, conn.msgtype, log_time if st is None else st, log_time, msg)

    def close(self) -> None:
        self._reader.close()

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _norm(msgtype: str) -> str:
    """``sensor_msgs/Image`` and ``sensor_msgs/msg/Image`` are the same type."""
    parts = str(msgtype).split("/")
    return f"{parts[0]}/{parts[-1]}" if len(parts) >= 2 else str(msgtype)


def open_bag(path: str | Path) -> Bag:
    """Open a ROS 1 ``.bag`` or a ROS 2 bag (directory, ``.db3`` or ``.mcap``) for reading.

    Returns an open :class:`Bag`; use it as a context manager (or call ``close``).

    Raises:
        BagError: the path does not exist, is not a bag, or cannot be read
            (truncated, corrupt, no type definitions).
    """
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - rosbags is a dependency
        raise BagError(f"reading bags needs rosbags ({exc}); pip install 'gdil[ros]'") from None
    p = Path(path)
    if not p.exists():
        raise BagError(f"bag: {p} does not exist")
    if p.is_file() and p.suffix not in (".bag", ".db3", ".mcap"):
        raise BagError(
            f"bag: {p} is not a bag; give a ROS 1 .bag file, a ROS 2 bag directory, "
            "or a .db3 / .mcap file"
        )
    if p.is_dir() and not (p / "metadata.yaml").exists():
        storage = sorted(p.glob("*.mcap")) + sorted(p.glob("*.db3"))
        if len(storage) != 1:
            raise BagError(
                f"bag: {p} is a directory without metadata.yaml; give the ROS 2 bag "
                "directory or its .db3 / .mcap file"
            )
        p = storage[0]
    if p.is_file() and p.stat().st_size == 0:
        raise BagError(f"bag: {p} is an empty file")
    errors = _reader_errors()
    try:
        # ROS 2 bags written without type definitions (older sqlite3 bags) are
        # decoded with the newest standard message set.
        reader = AnyReader([p], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except FileNotFoundError as exc:
        raise BagError(f"bag: {p} cannot be opened ({_why(exc)})") from None
    except errors as exc:
        raise BagError(
            f"bag: {p} cannot be read ({_why(exc)}); is it a complete, indexed bag? "
            "(rosbag reindex / ros2 bag reindex repair an interrupted recording)"
        ) from None
    return Bag(p, reader)


# ------------------------------------------------------------------- writing
#: ROS 2 storage formats :class:`BagWriter` writes.
STORAGES = ("mcap", "sqlite3")


class BagWriter:
    """Write a ROS 1 ``.bag`` or a ROS 2 bag (MCAP or sqlite3) atomically.

    Messages are built from the standard message types of the chosen ROS
    version (:attr:`types`; ROS 1 Noetic or the latest ROS 2) and serialised
    by rosbags. Everything is written to a temporary path beside ``path`` and
    renamed into place on a clean exit, so a failure never leaves half a bag.

    >>> with BagWriter("out.bag", ros=1) as w:                 # doctest: +SKIP
    ...     JS = w.types["sensor_msgs/msg/JointState"]
    ...     w.write("/joint_states", t_ns, JS(header=w.header(t_ns), name=[...], ...))

    Args:
        path: a ``.bag`` file (ROS 1) or a ROS 2 bag directory.
        ros: 1 or 2.
        storage: ROS 2 storage, ``"mcap"`` (default) or ``"sqlite3"``.
        overwrite: replace an existing bag at ``path``.
    """

    def __init__(
        self, path: str | Path, *, ros: int = 2, storage: str = "mcap", overwrite: bool = False
    ) -> None:
        from rosbags.typesys import Stores, get_typestore

        if ros not in (1, 2):
            raise InvalidInputError(f"ros: must be 1 or 2, got {ros!r}")
        if storage not in STORAGES:
            raise InvalidInputError(f"storage: must be one of {STORAGES}, got {storage!r}")
        self.path = Path(path)
        if ros == 1 and self.path.suffix != ".bag":
            raise InvalidInputError(f"path: a ROS 1 bag must end in .bag, got {self.path.name!r}")
        if self.path.exists() and not overwrite:
            raise InvalidInputError(f"path: {self.path} exists; remove it or pass overwrite=True")
        self.ros = ros
        self.storage = storage
        self.overwrite = overwrite
        self.typestore = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.LATEST)
        if ros == 1 and "tf2_msgs/msg/TFMessage" not in self.typestore.types:
            from rosbags.typesys import get_types_from_msg

            # rosbags' Noetic store lacks tf2_msgs; its one message is this.
            self.typestore.register(
                get_types_from_msg(
                    "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
                )
            )
        self.types = self.typestore.types
        self._tmp = self.path.with_name(f".{self.path.name}.partial")
        self._writer: Any = None
        self._conns: dict[str, Any] = {}

    def time(self, t_ns: int) -> Any:
        """A ``builtin_interfaces/Time`` of ``t_ns`` nanoseconds."""
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        return self.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)

    def duration(self, t_ns: int) -> Any:
        """A ``builtin_interfaces/Duration`` of ``t_ns`` nanoseconds."""
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        return self.types["builtin_interfaces/msg/Duration"](sec=sec, nanosec=nsec)

    def header(self, t_ns: int, frame_id: str = "") -> Any:
        """A ``std_msgs/Header`` (ROS 1's carries ``seq`` = 0)."""
        H = self.types["std_msgs/msg/Header"]
        if self.ros == 1:
            return H(seq=0, stamp=self.time(t_ns), frame_id=frame_id)
        return H(stamp=self.time(t_ns), frame_id=frame_id)

    def __enter__(self) -> BagWriter:
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        if self._tmp.is_dir():
            shutil.rmtree(self._tmp)
        elif self._tmp.exists():
            self._tmp.unlink()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.ros == 1:
            self._writer = Writer1(self._tmp)
        else:
            plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
            self._writer = Writer2(self._tmp, version=9, storage_plugin=plugin)
        self._writer.open()
        return self

    def write(self, topic: str, t_ns: int, msg: Any) -> None:
        """Append ``msg`` (a message of :attr:`types`) on ``topic`` at log time ``t_ns``."""
        msgtype = msg.__msgtype__
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore)
            self._conns[topic] = conn
        if self.ros == 1:
            raw = self.typestore.serialize_ros1(msg, msgtype)
        else:
            raw = self.typestore.serialize_cdr(msg, msgtype)
        self._writer.write(conn, int(t_ns), raw)

    def __exit__(self, exc_type: object, *rest: object) -> None:
        try:
            self._writer.close()
        finally:
            if exc_type is not None:
                if self._tmp.is_dir():
                    shutil.rmtree(self._tmp, ignore_errors=True)
                elif self._tmp.exists():
                    self._tmp.unlink()
        if exc_type is not None:
            return
        if self.ros == 2:
            # rosbags names the storage file after the bag directory: rename it too.
            for f in self._tmp.iterdir():
                if f.stem == self._tmp.name:
                    f.rename(self._tmp / f"{self.path.name}{f.suffix}")
            meta = self._tmp / "metadata.yaml"
            meta.write_text(meta.read_text().replace(self._tmp.name, self.path.name))
        if self.path.exists() and self.overwrite:
            if self.path.is_dir():
                shutil.rmtree(self.path)
            else:
                self.path.unlink()
        self._tmp.rename(self.path)
