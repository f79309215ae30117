// mi_shadeedit's editor page: one module for the standalone app (index.html, `mount`) and
// the Jupyter widget (anywidget's `render`).
//
// The page sends events and commands to Python as JSON; Python sends frames back (binary: a
// little-endian uint32 header length, the JSON header, then the pixels of the rectangle of
// the frame that changed: raw RGBA over a WebSocket, PNG or JPEG over Jupyter's comm) and its
// state as JSON. Every frame is acknowledged once it is on the canvas: Python draws the next
// one then, so that each frame shows the newest pointer move.

const MOVE_MS = 8 // pointer moves closer together than this are merged (the newest wins)
// Chromium's 'pointerrawupdate' fires as the input arrives; 'pointermove' waits for the
// next animation frame (up to 16 ms). It exists on secure pages only (localhost is).
const RAW_UPDATE = typeof window !== 'undefined' && 'onpointerrawupdate' in window
const BUTTONS = { 0: 1, 1: 3, 2: 2 } // DOM's button -> 1 left, 2 right, 3 middle
const TOOL_LABELS = { drag: 'Drag', scale: 'Scale', rotate: 'Turn', split: 'Split', square: 'Square' }

function modifiers (ev) {
  const mods = []
  if (ev.shiftKey) { mods.push('Shift') }
  if (ev.ctrlKey) { mods.push('Control') }
  if (ev.altKey) { mods.push('Alt') }
  if (ev.metaKey) { mods.push('Meta') }
  return mods
}

function element (tag, props = {}, parent = null) {
  const el = Object.assign(document.createElement(tag), props)
  if (parent) { parent.appendChild(el) }
  return el
}

/** The header and pixels of a binary frame message (an ArrayBuffer). */
export function readFrame (data) {
  const n = new DataView(data).getUint32(0, true)
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(data, 4, n)))
  return { header, pixels: new Uint8Array(data, 4 + n) }
}

/** The editor's view: toolbar, canvas, help and messages; `send` is set by its connection. */
export class EditorView {
  constructor (root, { width = 384, height = 384, files = false } = {}) {
    this.root = root
    this.send = () => {}
    this._down = undefined // the button held, while one is
    this._move = null // a pointer move not yet sent
    this._timer = null
    this._lastSent = -1e9
    this._image = null // the whole frame (raw frames are rectangles of it)
    this._decoding = false
    this._encoded = null // the newest encoded frame waiting to be decoded
    this._abort = new AbortController()
    this._build(width, height, files)
  }

  _build (width, height, files) {
    const root = this.root
    root.classList.add('shadeedit')
    const bar = element('div', { className: 'se-toolbar' }, root)
    this.toolButtons = {}
    for (const [key, tool] of [['d', 'drag'], ['s', 'scale'], ['t', 'rotate'], ['p', 'split'], ['q', 'square']]) {
      const b = element('button', { textContent: TOOL_LABELS[tool], title: `${TOOL_LABELS[tool]} (${key.toUpperCase()})` }, bar)
      b.dataset.tool = tool
      b.addEventListener('click', () => this.command('tool', { tool }))
      this.toolButtons[tool] = b
    }
    element('span', { className: 'se-gap' }, bar)
    this.undoButton = element('button', { textContent: 'Undo', title: 'Undo (Ctrl+Z)', disabled: true }, bar)
    this.undoButton.addEventListener('click', () => this.command('undo'))
    this.redoButton = element('button', { textContent: 'Redo', title: 'Redo (Ctrl+Y)', disabled: true }, bar)
    this.redoButton.addEventListener('click', () => this.command('redo'))
    const reset = element('button', { textContent: 'View', title: "Back to the scene's camera (R)" }, bar)
    reset.addEventListener('click', () => this.command('reset_view'))
    this.soundButton = element('button', { textContent: 'Folds', title: 'Soundness overlay (F)' }, bar)
    this.soundButton.addEventListener('click', () => this.command('soundness'))
    const help = element('button', { textContent: '?', title: 'Keys (?)', className: 'se-help-button' }, bar)
    help.addEventListener('click', () => this.toggleHelp())

    const stage = this.stage = element('div', { className: 'se-stage' }, root)
    Object.assign(stage.style, { width: `${width}px`, height: `${height}px` })
    this.canvas = element('canvas', { className: 'se-frame', width, height }, stage)
    this.context = this.canvas.getContext('2d')
    // Keys go to a hidden text field that takes the focus when the canvas is clicked: a
    // notebook's own shortcuts leave keys typed into a field alone.
    this.keys = element('input', { className: 'se-keys', type: 'text', tabIndex: -1, autocomplete: 'off', spellcheck: false }, stage)
    this.help = element('div', { className: 'se-help', hidden: true }, stage)
    this.status = element('div', { className: 'se-status' }, root)
    this.message = element('span', { className: 'se-message' }, this.status)
    this.edits = element('span', { className: 'se-edits' }, this.status)

    if (files) { this._buildFiles(root) }
    this._listen()
  }

  _buildFiles (root) {
    const row = element('div', { className: 'se-files' }, root)
    this.editsPath = element('input', { type: 'text', className: 'se-edits-path', title: 'Edit file (JSON) on the machine running shadeedit' }, row)
    const save = element('button', { textContent: 'Save edits' }, row)
    save.addEventListener('click', () => this.command('save', { path: this.editsPath.value }))
    const load = element('button', { textContent: 'Load edits' }, row)
    load.addEventListener('click', () => this.command('load', { path: this.editsPath.value }))
    const out = element('div', { className: 'se-files' }, root)
    this.renderPath = element('input', { type: 'text', className: 'se-render-path', title: 'Image to write: .png, .jpg or .exr' }, out)
    this.renderSpp = element('input', { type: 'number', className: 'se-render-spp', min: 1, value: 64, title: 'Samples per pixel' }, out)
    this.renderButton = element('button', { textContent: 'Render' }, out)
    this.renderButton.addEventListener('click', () => this.command('render', {
      path: this.renderPath.value, spp: Number(this.renderSpp.value)
    }))
    this.progress = element('progress', { className: 'se-progress', max: 1, value: 0, hidden: true }, out)
  }

  _listen () {
    const canvas = this.canvas
    const opts = { signal: this._abort.signal }
    const position = (ev) => ({ x: ev.offsetX, y: ev.offsetY, modifiers: modifiers(ev), timestamp: ev.timeStamp / 1000 })
    canvas.addEventListener('pointerdown', (ev) => {
      ev.preventDefault()
      if (this._down !== undefined) { return }
      this._down = BUTTONS[ev.button] || 1
      try { canvas.setPointerCapture(ev.pointerId) } catch (e) { }
      this.keys.focus({ preventScroll: true })
      this.send({ type: 'pointer_down', button: this._down, ...position(ev) })
    }, opts)
    const move = (ev) => {
      if (this._down === undefined) { return } // no button down: the editor has no use for it
      this._move = { type: 'pointer_move', button: this._down, ...position(ev) }
      if (!this._timer) {
        const wait = this._lastSent + MOVE_MS - performance.now()
        if (wait <= 0) { this._flush() } else { this._timer = setTimeout(() => this._flush(), wait) }
      }
    }
    if (RAW_UPDATE) {
      canvas.addEventListener('pointerrawupdate', move, opts)
    } else {
      canvas.addEventListener('pointermove', move, opts)
    }
    const up = (ev) => {
      if (this._down === undefined) { return }
      this._flush() // a held move goes before the release
      this.send({ type: 'pointer_up', button: this._down, ...position(ev) })
      this._down = undefined
      try { canvas.releasePointerCapture(ev.pointerId) } catch (e) { }
    }
    canvas.addEventListener('pointerup', up, opts)
    canvas.addEventListener('pointercancel', up, opts)
    canvas.addEventListener('contextmenu', (ev) => { ev.preventDefault(); ev.stopPropagation() }, opts)
    this.keys.addEventListener('keydown', (ev) => this.onKey(ev), opts)
    // The focus goes where a click puts it: after a click on the canvas (mouse-down's
    // default would move it to the page), on the help, or on a toolbar button, back to keys.
    const refocus = () => this.keys.focus({ preventScroll: true })
    canvas.addEventListener('mousedown', (ev) => ev.preventDefault(), opts)
    canvas.addEventListener('pointerup', refocus, opts)
    this.help.addEventListener('click', () => { this.toggleHelp(false); refocus() }, opts)
    this.keys.addEventListener('input', () => { this.keys.value = '' }, opts)
    if (typeof ResizeObserver !== 'undefined') {
      this._resize = new ResizeObserver(() => this.sendSize())
      this._resize.observe(this.stage)
    }
  }

  /** A key typed in the editor (its hidden key field, or the app's page): sent to Python
   * if it is one of the editor's, "?" and Esc for the help; any other stays the page's. */
  onKey (ev) {
    if (ev.key === '?' || (ev.key === 'Escape' && !this.help.hidden)) {
      this.toggleHelp(ev.key === 'Escape' ? false : undefined)
    } else if (this._handles(ev)) {
      this._flush()
      this.send({ type: 'key_down', key: ev.key, modifiers: modifiers(ev), timestamp: ev.timeStamp / 1000 })
    } else {
      return
    }
    ev.preventDefault()
    ev.stopPropagation() // not the notebook's shortcut for the same key
  }

  /** The editor's keys (any other, e.g. Ctrl+S, stays the page's). */
  _handles (ev) {
    const key = ev.key.toLowerCase()
    if (ev.ctrlKey || ev.metaKey) { return key === 'z' || key === 'y' }
    return !ev.altKey && key.length === 1 && 'rdstpqf'.includes(key)
  }

  _flush () {
    if (this._timer) { clearTimeout(this._timer); this._timer = null }
    const move = this._move
    this._move = null
    if (move) {
      this._lastSent = performance.now()
      this.send(move)
    }
  }

  /** The view's size in logical pixels and the screen's pixels per logical pixel. */
  sendSize () {
    const w = this.stage.clientWidth
    const h = this.stage.clientHeight
    if (w > 0 && h > 0) {
      this.send({ type: 'resize', width: w, height: h, pixel_ratio: window.devicePixelRatio || 1 })
    }
  }

  /** A page is connected: its size, then hello (Python answers with its state and a frame). */
  hello (wantLink = false) {
    this.sendSize()
    this.send({ type: 'hello', origin: window.location.origin, want_link: wantLink })
  }

  command (name, args = {}) {
    this.send({ type: 'command', name, ...args })
    this.keys.focus({ preventScroll: true })
  }

  toggleHelp (show) {
    this.help.hidden = show === undefined ? !this.help.hidden : !show
  }

  // ------------------------------------------------------------ what Python sends
  receive (message, pixels = null) {
    if (message.type === 'frame') {
      message.arrived = performance.now()
      if (message.format === 'raw') {
        this._paintRaw(message, pixels)
        this._shown(message)
      } else {
        this._encoded = { header: message, pixels }
        this._decodeNext()
      }
    } else if (message.type === 'state') {
      this._showState(message)
    } else if (message.type === 'progress') {
      this.progress.hidden = message.done >= message.total
      this.progress.max = message.total
      this.progress.value = message.done
    } else if (message.type === 'paths') {
      if (this.editsPath && !this.editsPath.value) { this.editsPath.value = message.edits }
      if (this.renderPath && !this.renderPath.value) { this.renderPath.value = message.render }
    }
  }

  _size (w, h) {
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w
      this.canvas.height = h
      return true
    }
    return false
  }

  _paintRaw (header, pixels) {
    const W = header.frame_width
    const H = header.frame_height
    let { x, y, width: w, height: h } = header
    let image = this._image
    if (!image || image.width !== W || image.height !== H) { image = this._image = new ImageData(W, H) }
    for (let row = 0; row < h; row++) {
      image.data.set(pixels.subarray(row * w * 4, (row + 1) * w * 4), ((y + row) * W + x) * 4)
    }
    if (this._size(W, H) || this._stale) { x = 0; y = 0; w = W; h = H; this._stale = false }
    if (w > 0 && h > 0) { this.context.putImageData(image, 0, 0, x, y, w, h) }
  }

  _decodeNext () {
    if (this._decoding || !this._encoded) { return }
    const { header, pixels } = this._encoded
    this._encoded = null // older frames that come while this decodes are dropped
    this._decoding = true
    const done = () => { this._decoding = false; this._decodeNext() }
    createImageBitmap(new Blob([pixels], { type: `image/${header.format}` })).then((bitmap) => {
      this._size(header.frame_width, header.frame_height)
      this.context.drawImage(bitmap, header.x, header.y)
      bitmap.close()
      this._stale = true // the raw frame kept is not what the canvas shows now
      this._shown(header)
      done()
    }, done)
  }

  _shown (header) {
    const d = this.canvas.dataset
    d.shadeeditFrame = header.index
    d.shadeeditArrived = header.arrived
    d.shadeeditSwapped = performance.now()
    d.shadeeditSpp = header.spp
    if (header.t !== undefined && header.t !== null) { d.shadeeditMoveTime = header.t }
    this.canvas.dispatchEvent(new CustomEvent('shadeedit-frame', { bubbles: true, detail: header }))
    this.send({ type: 'ack', index: header.index })
  }

  _showState (state) {
    for (const [tool, b] of Object.entries(this.toolButtons)) { b.classList.toggle('se-active', tool === state.tool) }
    this.undoButton.disabled = !state.can_undo
    this.redoButton.disabled = !state.can_redo
    this.soundButton.classList.toggle('se-active', state.soundness)
    this.message.textContent = state.message || state.notice || ''
    this.message.classList.toggle('se-notice', !state.message)
    this.edits.textContent = `${state.edits} edit${state.edits === 1 ? '' : 's'}`
    this.root.dataset.tool = state.tool
    this.root.dataset.edits = state.edits
    if (state.help && !this.help.childElementCount) {
      element('h3', { textContent: 'Keys and mouse' }, this.help)
      const table = element('table', {}, this.help)
      for (const [keys, what] of state.help) {
        const tr = element('tr', {}, table)
        element('td', { textContent: keys }, tr)
        element('td', { textContent: what }, tr)
      }
    }
  }

  destroy () {
    this._abort.abort()
    if (this._resize) { this._resize.disconnect() }
    if (this._timer) { clearTimeout(this._timer) }
  }
}

/** How messages travel: a WebSocket where there is one, else `fallback` (the comm). */
export class Connection {
  constructor (view, fallback = null) {
    this.view = view
    this.fallback = fallback
    this.ws = null
    view.send = (message) => this.send(message)
  }

  send (message) {
    const ws = this.ws
    if (ws && ws.readyState === 1) {
      try { ws.send(JSON.stringify(message)); return } catch (e) { }
    }
    if (this.fallback) { this.fallback(message) }
  }

  /** Open a socket to `url`; `onOpen` and `onClose` say when it is up and gone. */
  open (url, onOpen = () => {}, onClose = () => {}) {
    let ws
    try { ws = new WebSocket(url) } catch (e) { onClose(); return }
    ws.binaryType = 'arraybuffer'
    ws.onopen = () => { this.ws = ws; onOpen() }
    ws.onmessage = (m) => {
      if (m.data instanceof ArrayBuffer) {
        const { header, pixels } = readFrame(m.data)
        this.view.receive(header, pixels)
      } else {
        this.view.receive(JSON.parse(m.data))
      }
    }
    ws.onclose = () => {
      if (this.ws === ws) { this.ws = null }
      onClose()
    }
  }

  close () {
    if (this.ws) { const ws = this.ws; this.ws = null; ws.onclose = null; ws.close() }
  }
}

/** The standalone app's page (index.html): the editor over its server's WebSocket. */
export function mount (root, { url, width, height }) {
  const view = new EditorView(root, { width, height, files: true })
  const connection = new Connection(view)
  const connect = () => connection.open(url, () => {
    view.message.textContent = ''
    view.hello()
  }, () => {
    // The server went (or restarts): say so, and try again.
    view.message.textContent = 'not connected to shadeedit; retrying...'
    setTimeout(connect, 1000)
  })
  connect()
  // The page is the editor's: keys typed anywhere on it but in a text field are its keys.
  document.addEventListener('keydown', (ev) => {
    const t = ev.target
    if (t === view.keys || (t && (t.tagName === 'INPUT' || t.tagName === 'TEXTAREA'))) { return }
    view.onKey(ev)
  })
  view.keys.focus({ preventScroll: true })
  return view
}

/** anywidget's entry point: the Jupyter widget (mi_shadeedit.widget.Editor). */
function render ({ model, el }) {
  const [width, height] = model.get('_size')
  const view = new EditorView(el, { width, height })
  const connection = new Connection(view, (message) => model.send(message))
  const onCustom = (message, buffers) => {
    if (message.type === 'link') {
      // The kernel serves a direct socket (the browser may be on its machine): frames then
      // come as raw pixels over it. If it cannot be reached or closes, the comm carries on.
      connection.open(message.url, () => view.hello(), () => view.hello(false))
    } else if (message.type === 'frame') {
      const b = buffers[0]
      view.receive(message, new Uint8Array(b.buffer, b.byteOffset, b.byteLength))
    } else {
      view.receive(message)
    }
  }
  model.on('msg:custom', onCustom)
  view.hello(typeof WebSocket !== 'undefined')
  return () => {
    model.off('msg:custom', onCustom)
    connection.close()
    view.destroy()
  }
}

export default { render }
