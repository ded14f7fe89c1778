// Render the maths with the KaTeX shipped under assets/katex/: the .arithmatex elements that
// pymdownx.arithmatex (generic mode) writes, and the table-of-contents entries of headings that
// hold maths (the TOC keeps their \( ... \) as text). Material's document$ fires on every page.
const katexOptions = {
  delimiters: [
    { left: "\\(", right: "\\)", display: false },
    { left: "\\[", right: "\\]", display: true },
  ],
  throwOnError: false,
};
document$.subscribe(({ body }) => {
  body.querySelectorAll(".arithmatex").forEach((element) => {
    renderMathInElement(element, katexOptions);
  });
  body.querySelectorAll(".md-nav__link").forEach((link) => {
    if (link.textContent.includes("\\(")) renderMathInElement(link, katexOptions);
  });
});
