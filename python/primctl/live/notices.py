"""What the demonstrator is told while moving, as text: the console (live/controller.py) and the live view
(view/live.py) say it alike. `names` (node -> name, from the knowledge base the session continues) puts each
primitive's name beside its number: 'recognizing 4 "walk" (0.97)'."""

from primctl.kb.names import called

NO_PRIMITIVE = "no primitive yet"


def segment_text(m, names=None) -> str:
    """'segment 12: frames 340-460 -> primitive 4 "walk"': a segment_event_t (a segment ended and was placed)."""
    where = f"primitive {called(m.node, names)}" if m.node else NO_PRIMITIVE
    return f"segment {m.segment}: frames {m.start_frame}-{m.end_frame} -> {where}"


def recognizing_text(m, names=None) -> str:
    """'recognizing 4 (0.97)': a recognition_event_t (the primitive recognized in the motion going on)."""
    return f"recognizing {called(m.node, names)} ({m.probability:.2f})"


def next_text(m, names=None) -> str:
    """'next: 5 (0.62), 2 (0.20)': a prediction_event_t (the primitives most likely to follow), most likely first."""
    return "next: " + ", ".join(f"{called(node, names)} ({p:.2f})" for node, p in zip(m.next_nodes, m.probabilities))


def new_primitive_text(m, names=None) -> str:
    """'new primitive 7 (under 2, from 3 segments)': a primitive_event_t of kind FORMED."""
    return f"new primitive {m.node} (under {called(m.parent, names)}, from {m.num_members} segments)"


def recognized_text(m, names=None) -> str:
    """'recognized primitive 4 "walk" (distance 3.2)': a primitive_event_t of kind RECOGNIZED (a segment placed
    in a known primitive)."""
    return f"recognized primitive {called(m.node, names)} (distance {m.distance:.1f})"


def new_transition_text(m, names=None) -> str:
    """'new transition 4 "walk" -> 5': a transition_event_t with count 1."""
    return f"new transition {called(m.from_node, names)} -> {called(m.to_node, names)}"


def after_text(m, names=None) -> str:
    """'(after primitive 4 "walk")': what a prediction follows."""
    return f"(after primitive {called(m.from_node, names)})"
