// Foldable panel sections: each section's heading is a button that folds the section away,
// remembered per browser, so the lights or clipping controls can stay on screen.

const STORE_KEY = 'volserve.folded';

function load() {
  try { return new Set(JSON.parse(localStorage.getItem(STORE_KEY) || '[]')); } catch (e) { return new Set(); }
}

/** Make every `section > h2` (or a `.section-head` holding one) under `root` fold its section. */
export function foldableSections(root) {
  const folded = load();
  const save = () => {
    try { localStorage.setItem(STORE_KEY, JSON.stringify([...folded])); } catch (e) { /* private mode: no memory */ }
  };
  for (const section of root.querySelectorAll(':scope > section')) {
    const h2 = section.querySelector(':scope > h2, :scope > .section-head > h2');
    if (!h2) continue;
    const key = h2.id || h2.textContent.trim();
    const button = document.createElement('button');
    button.type = 'button';
    button.className = 'fold';
    button.append(...h2.childNodes);
    h2.append(button);
    const set = (on) => {
      section.classList.toggle('folded', on);
      button.setAttribute('aria-expanded', String(!on));
      button.title = on ? 'Show this section' : 'Fold this section away';
    };
    set(folded.has(key));
    button.addEventListener('click', () => {
      const on = !section.classList.contains('folded');
      if (on) folded.add(key); else folded.delete(key);
      save();
      set(on);
    });
  }
}
