"""What the demonstrator is told while moving, as text: the console (live/controller.py) and the live view
(view/live.py) say it alike."""


def recognizing_text(m) -> str:
    """'recognizing 4 (0.97)': a recognition_event_t (the primitive recognized in the motion going on)."""
    return f"recognizing {m.node} ({m.probability:.2f})"


def next_text(m) -> str:
    """'next: 5 (0.62), 2 (0.20)': a prediction_event_t (the primitives most likely to follow), most likely first."""
    return "next: " + ", ".join(f"{node} ({p:.2f})" for node, p in zip(m.next_nodes, m.probabilities))


def new_primitive_text(m) -> str:
    """A primitive_event_t of kind FORMED."""
    return f"new primitive {m.node} (under {m.parent}, from {m.num_members} segments)"


def recognized_text(m) -> str:
    """A primitive_event_t of kind RECOGNIZED (a segment placed in a known primitive)."""
    return f"recognized primitive {m.node} (distance {m.distance:.1f})"


def new_transition_text(m) -> str:
    """A transition_event_t with count 1."""
    return f"new transition {m.from_node} -> {m.to_node}"
